"""The simulated world: the wiping station (UR5e, sponge, surfaces, F/T sensor), the UR5e's
kinematics, the simulated person who teaches by hand, disturbances and F/T fault injection."""
