"""The tail's structure and circuit in the rotating frame (paper section 2.1 and 2.3.1).

* :mod:`~piezotail_env.structure.beam`: Hermite finite elements of the unimorph (eqs. 38-40),
  clamped root, modal analysis;
* :mod:`~piezotail_env.structure.electrics`: the circuit recursion and the closed-form harvester
  (eqs. 28-30, 35-37);
* :mod:`~piezotail_env.structure.newmark`: Newmark average acceleration with the condensed circuit
  (eqs. 41-48) and the root torque.

No fluid and no Gymnasium here.
"""
