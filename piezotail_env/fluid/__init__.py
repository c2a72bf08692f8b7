"""Hydrodynamic models of the tail: the nonlinear 3D UVLM (:mod:`~piezotail_env.fluid.uvlm`) and its
linearisation about the undeformed plate (:mod:`~piezotail_env.fluid.linear`). No structure here:
the coupled solvers of :mod:`piezotail_env.solvers` combine a fluid model with the beam."""
