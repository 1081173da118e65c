"""Static state-feedback designs: LQR, LQRd, PD2p, gain structures, the design result type."""
