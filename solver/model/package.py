"""Generated model packages: a user's bearing or machine as a folder of generated code.

``mancal derive --topology FILE --out DIR`` writes a *model package*::

    DIR/__init__.py        docstring naming the source file
    DIR/manifest.json      format, parameters (packed order), states, inputs, weights, bearings,
                           functions, sha256 of every file
    DIR/numpy_model.py     A(p), B(p), B_t(p, t), rhs(x, u, t, p), per-bearing figures
    DIR/casadi_model.py    the same in CasADi (imported only when asked for)

What the runtime reads of ``manifest.json``: ``format`` (``"mancal-model-package/1"``),
``name``, ``description``, ``parameters`` (``[{name, value, unit}]`` in the packed order of
``p``, equal to ``numpy_model.PARAMETERS``), ``states`` and ``inputs`` (``[{name, unit}]``),
``weights`` (``Q``, ``R``), ``time_periodic`` and, for a time-periodic package,
``excitation.omega`` (the name of the electrical-frequency parameter; ``B_t`` has period
``pi / w``), ``functions`` (every one must exist in ``numpy_model.py``), ``files`` (sha256 of
each file, all checked before anything is imported) and ``bearings``: per bearing its
``name``, ``inputs``, ``coils`` (each ``{name, bias_parameter, control}``: the coil current
``bias + control . u_b``), ``poles`` (``{angle, ...}``), ``B_sat`` and ``functions`` (the
names of its ``stiffness``, ``current_gain``, ``inductance``, ``flux_density``, ``bias_force``,
``force`` and ``pole_flux_density`` functions). A bearing's gap is the parameter
``<bearing>.gap`` (or ``gap`` for a single bearing); the sensor-to-bearing map is
``numpy_model.sensor_to_bearing(p)`` when generated, else the rigid rotor's interpolation between
the parameters ``<plane>.position`` and ``<bearing>.position`` (identity for a point mass).

:func:`load_model_package` reads and verifies such a folder and :func:`mancal.load_system`
turns it into a :class:`~mancal.model.systems.System` (``mancal --system DIR``), whose design
matrices come from the package's ``A``/``B``, whose weights come from the manifest and whose
time-periodic and nonlinear models (simulation, Floquet analysis, region of attraction) are the
package's ``B_t`` and ``rhs``.

Parameter files that point to a package
---------------------------------------
A TOML file with ``kind = "model-package"`` loads a package with some parameters changed::

    kind = "model-package"
    name = "my-bearing-hot"          # optional (default: the package's name)
    description = "..."              # optional
    package = "../my_bearing"        # the folder, relative to this file (or absolute)

    [parameters]                     # optional: new SI values by parameter name
    gap = 6.0e-4
    bias_current = 2.5

    [weights]                        # optional: Q/Q_diag and R/R_diag, as in any parameter file
    R_diag = [1, 1, 1, 1]

Every parameter name must be one of the package's (``manifest.json`` ``parameters``); the
values replace the manifest's in the packed vector ``p``.

Trust
-----
A package folder is code: loading it *runs its Python* (the generated modules). Trust a package
as you would any Python package, and load only packages you generated or trust. The hashes in
the manifest detect a file changed after generation, not a malicious package; what they do
guarantee is that the code run is the code hashed: each file is read once, its sha256 checked,
and those bytes compiled with :func:`compile` and executed in a fresh module (no cached
bytecode from ``__pycache__`` is read). Every value of the manifest is checked against the
plausibility ranges of the topology and machine files (:mod:`mancal.model.plausibility`): a
negative mass or a gap of ``1e300`` m is refused, naming ``manifest.json`` and the parameter.

The modules are named after the folder and their content
(``mancal_model_package_<digest>_numpy_model``) and never enter ``sys.path`` or
``sys.modules``, so two packages (or two versions of one) can be loaded in the same process.
The loader is :mod:`mancal.model.package_loader`, the plant :mod:`mancal.model.package_plant`,
the bearing figures :mod:`mancal.model.bearing_report`; their public names are importable from
here.
"""
from __future__ import annotations

from mancal.model.bearing_report import BearingReport, bearing_figures, load_capacity
from mancal.model.package_loader import (BEARING_FUNCTIONS, FORMAT, MANIFEST, ModelPackage, PackageBearing,
                                         is_model_package, load_model_package)
from mancal.model.package_plant import PackageParameters, PackagePlant, parse_package_file
from mancal.model.package_writer import write_test_package

__all__ = [
    "FORMAT", "MANIFEST", "BEARING_FUNCTIONS", "ModelPackage", "PackageBearing", "PackageParameters",
    "PackagePlant", "load_model_package", "is_model_package", "parse_package_file", "BearingReport",
    "bearing_figures", "load_capacity", "write_test_package",
]
