"""Static state-feedback control laws: LQR, LQRd, PD2p, structured, gain structures, the design result type.

The entry point of every design is :func:`mancal.design` (:func:`mancal.laws.dispatch.design`).

Examples
--------
>>> import mancal
>>> from mancal.laws.lqr import lqr_gain
>>> result = mancal.design(mancal.load_system("academic"), "pd2p")
>>> round(result.p, 4), round(result.d, 4)
(-3.6959, -4.3791)
"""
