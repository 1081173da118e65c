"""The model layer: parameter files, systems ready for design, the generated model evaluated."""
