"""Physical constants (SI units).

The paper does not state mu or the Earth radius; these are the values used
throughout the project (WGS-84 / EGM-96).
"""

#: Earth's gravitational parameter [m^3/s^2] (EGM-96 / WGS-84).
MU_EARTH = 3.986004418e14
#: Earth's equatorial radius [m] (WGS-84), used to turn altitudes into radii.
R_EARTH = 6378137.0
#: Revolutions per minute to rad/s.
RPM = 2.0 * 3.141592653589793 / 60.0
#: Degrees to radians.
DEG = 3.141592653589793 / 180.0
