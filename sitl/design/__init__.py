"""Design toolchain of the inner-loop H-infinity law and the outer loops (paper Sect. 3), plant-independent.

Pipeline (each step comparable with MATLAB's Robust Control Toolbox):

    normalise        G_n = D_e^-1 G D_u (Eqs. 24-26)
    weights          W_S (Eq. 27), W_u (Eq. 28), W_A (Eq. 30) as diagonal named StateSpace
    uncertainty      uncertain entries from the nonlinear slopes, random models (usample), additive envelope
    synthesis        generalized plant of Fig. 4 and the H-infinity controller (hinfsyn)
    robustness       nominal stability, small-gain test sup sigma_max(M) < 1 (Eq. 31), sigma of S, KS, T
    reduction        balanced truncation order by order with the robust-stability stop criterion (balred)
    paper_bank_loop  the paper's bank loop (Eq. 35): root-locus choice of its gain, reported for comparison
                     (the flown outer loops: autopilot.guidance.OuterLoops, analysed in lateral_loops, heading)
    discretise       Tustin at the autopilot rate, discrete closed-loop check (c2d)
    export           params/controllers/NAME.npz with the airframe's config hash
"""
