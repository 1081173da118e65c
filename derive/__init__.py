"""First-principles SymPy derivations of the motor-bearing model and the code generators.

The thesis's machine: :mod:`~mancal.derive.symbols`, :mod:`~mancal.derive.electromagnet`,
:mod:`~mancal.derive.magnetizing`, :mod:`~mancal.derive.network`, :mod:`~mancal.derive.rotor`,
:mod:`~mancal.derive.statespace`; its printed formulas (:mod:`~mancal.derive.printed`) and the
audit (:mod:`~mancal.derive.audit`).

Any bearing topology and machine: the parameters and their long names
(:mod:`~mancal.derive.parameters`), the reluctance network and its elimination
(:mod:`~mancal.derive.nodal`) over shared expression graphs (:mod:`~mancal.derive.dag`), the
topology's model (:mod:`~mancal.derive.topology`), a machine's bearings
(:mod:`~mancal.derive.bearings`) on the rigid rotor (:mod:`~mancal.derive.rigid_rotor`,
:mod:`~mancal.derive.machine`) and its model package (:mod:`~mancal.derive.package`).

Claims files: their format (:mod:`~mancal.derive.claims_file`), formulas
(:mod:`~mancal.derive.formula`), the systems they are checked against
(:mod:`~mancal.derive.claim_systems`), exact arithmetic (:mod:`~mancal.derive.exact`) and the
check (:mod:`~mancal.derive.claims`).

Code generation: the functions' specs (:mod:`~mancal.derive.specs`), what each computes
(:mod:`~mancal.derive.plan`), their text (:mod:`~mancal.derive.codegen`) and the files
(:mod:`~mancal.derive.generate`).
"""
