"""Running the closed loop: the simulator on the compiled template, the Python sampled loop and
its plants (MuJoCo here, Radau in ftcarm.oracles), a controller as a step function, results
and logs."""
