"""The air the vehicle flies through (docs/wind.md): a steady mean wind with shear, Dryden
turbulence (MIL-F-8785C), discrete 1-cosine and random gusts, composed by one
:class:`~waypoint_mpc.atmosphere.field.WindField` whose :class:`~waypoint_mpc.atmosphere.
field.WindStream` realises the wind at the vehicle online, as it flies. Ground frame,
x, y horizontal, z up, SI units. Needs nothing of the package but its errors and compiler."""
