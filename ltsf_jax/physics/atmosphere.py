"""The atmosphere's mass density for drag (docs/model.md §13.2): an exponential model built in,
NRLMSIS 2.1 through the optional extra ``pymsis``.

Both take the altitude above the WGS 84 ellipsoid to first order in its flattening ``f``,
``h = |R| - R_E (1 - f sin^2 phi)`` (``phi`` the geocentric latitude, ``R`` the point from the
Earth's centre): within 50 m of the geodetic altitude below 1000 km.

- `ExponentialAtmosphere`: Vallado's piecewise exponential model (*Fundamentals of
  Astrodynamics and Applications*, 4th ed., Table 8-4), ``rho = rho_i exp(-(h - h_i)/H_i)`` in
  the band ``h_i <= h < h_{i+1}``; static, the same by day and night. Differentiable.
- `Msis`: NRLMSIS 2.1 (Emmert et al. 2021) at the place and time of each point, for a given
  epoch (UTC) and solar and geomagnetic activity. It runs in Fortran outside JAX (a
  ``jax.pure_callback``, about 0.1 ms per call); its derivative is the vertical one
  (``d rho/dh`` by a central difference of 1 km), the horizontal gradients, thousands of km
  long, are left out.
"""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ..core.display import fields_repr
from ..core.validation import EARTH_RADIUS_M, check_finite

EARTH_FLATTENING = 1.0 / 298.257223563
"""The WGS 84 flattening ``f``."""
EARTH_ROTATION_RAD_S = 7.292115e-5
"""The Earth's sidereal rotation rate, rad/s: the atmosphere turns with it."""
MIN_DRAG_ALTITUDE_M = 100e3
"""The lowest altitude at which a body may fly under drag, m."""

EXPONENTIAL_TABLE = (
    # (base altitude h_i km, density rho_i kg/m^3, scale height H_i km): Vallado, Table 8-4
    (0.0, 1.225, 7.249),
    (25.0, 3.899e-2, 6.349),
    (30.0, 1.774e-2, 6.682),
    (40.0, 3.972e-3, 7.554),
    (50.0, 1.057e-3, 8.382),
    (60.0, 3.206e-4, 7.714),
    (70.0, 8.770e-5, 6.549),
    (80.0, 1.905e-5, 5.799),
    (90.0, 3.396e-6, 5.382),
    (100.0, 5.297e-7, 5.877),
    (110.0, 9.661e-8, 7.263),
    (120.0, 2.438e-8, 9.473),
    (130.0, 8.484e-9, 12.636),
    (140.0, 3.845e-9, 16.149),
    (150.0, 2.070e-9, 22.523),
    (180.0, 5.464e-10, 29.740),
    (200.0, 2.789e-10, 37.105),
    (250.0, 7.248e-11, 45.546),
    (300.0, 2.418e-11, 53.628),
    (350.0, 9.518e-12, 53.298),
    (400.0, 3.725e-12, 58.515),
    (450.0, 1.585e-12, 60.828),
    (500.0, 6.967e-13, 63.822),
    (600.0, 1.454e-13, 71.835),
    (700.0, 3.614e-14, 88.667),
    (800.0, 1.170e-14, 124.64),
    (900.0, 5.245e-15, 181.05),
    (1000.0, 3.019e-15, 268.00),
)
EXPONENTIAL_TABLE_SI = np.asarray(EXPONENTIAL_TABLE) * np.array([1e3, 1.0, 1e3])
"""`EXPONENTIAL_TABLE` in m, kg/m^3, m."""
MSIS_EXTRA = "the NRLMSIS atmosphere needs the optional extra pymsis: pip install 'ltsf_jax[msis]'"


def altitude_m(position_m: Float[ArrayLike, "... 3"]) -> Float[Array, ...]:
    """Altitude of a point ``R`` (m, from the Earth's centre, the Earth's axis along z) above the
    WGS 84 ellipsoid to first order in its flattening (module docstring), m."""
    R = jnp.asarray(position_m)
    r = jnp.sqrt(jnp.sum(R * R, axis=-1))
    sin2 = (R[..., 2] / r) ** 2
    return r - EARTH_RADIUS_M * (1.0 - EARTH_FLATTENING * sin2)


class ExponentialAtmosphere(eqx.Module):
    """Vallado's exponential atmosphere (module docstring, `EXPONENTIAL_TABLE`); it has no settings."""

    __repr__ = fields_repr

    def density_kg_m3(
        self, altitude_m: Float[ArrayLike, ...], position_m=None, t_s=None
    ) -> Float[Array, ...]:
        """``rho(h) = rho_i exp(-(h - h_i)/H_i)`` in the band of ``altitude_m``, kg/m^3 (the
        place and time are not used)."""
        table = EXPONENTIAL_TABLE_SI
        h = jnp.asarray(altitude_m)
        band = jnp.clip(jnp.searchsorted(jnp.asarray(table[:, 0]), h, side="right") - 1, 0, len(table) - 1)
        base, rho, scale = (jnp.asarray(table[:, k])[band] for k in range(3))
        return rho * jnp.exp(-(h - base) / scale)

    def describe(self) -> dict:
        """The atmosphere as plain JSON types (a dataset attribute, read back by `atmosphere_of`)."""
        return {"model": "exponential"}


def require_pymsis():
    """The ``pymsis`` module, or a one-line ``ImportError`` saying which extra to install."""
    try:
        import pymsis  # the optional extra: imported where an NRLMSIS atmosphere is asked for
    except ImportError:
        raise ImportError(MSIS_EXTRA) from None
    return pymsis


def check_activity(name: str, value: float, top: float) -> float:
    """A solar or geomagnetic index in ``[0, top]``."""
    v = check_finite(name, value)
    if not 0.0 <= v <= top:
        raise ValueError(f"{name} must be in [0, {top:g}], got {value!r}")
    return v


class Msis(eqx.Module):
    """NRLMSIS 2.1 at each point's place and time (module docstring); needs ``pymsis``.

    ``epoch_utc``: the UTC time of the run's start, ISO 8601 (``"2010-01-01T12:00"``);
    ``f107``, ``f107a``: the daily and 81-day mean solar radio flux F10.7 (sfu, ``[0, 500]``);
    ``ap``: the daily geomagnetic index Ap (``[0, 400]``), taken for all seven of MSIS's Ap
    entries. The Earth turns from its sidereal angle at the epoch (IAU 1982 GMST).
    """

    epoch_utc: str = "2010-01-01T12:00"
    f107: float = 150.0
    f107a: float = 150.0
    ap: float = 4.0

    def __check_init__(self):
        require_pymsis()
        check_activity("f107", self.f107, 500.0)
        check_activity("f107a", self.f107a, 500.0)
        check_activity("ap", self.ap, 400.0)
        try:
            np.datetime64(self.epoch_utc, "ms")
        except ValueError:
            raise ValueError(
                f"epoch_utc must be an ISO 8601 UTC time such as '2010-01-01T12:00', got {self.epoch_utc!r}"
            ) from None

    __repr__ = fields_repr

    @property
    def sidereal_angle0_rad(self) -> float:
        """Greenwich mean sidereal angle at the epoch (IAU 1982), rad."""
        epoch = np.datetime64(self.epoch_utc, "ms")
        days = (epoch - np.datetime64("2000-01-01T12:00", "ms")) / np.timedelta64(1, "D")
        T = days / 36525.0
        seconds = 67310.54841 + (876600.0 * 3600.0 + 8640184.812866) * T + 0.093104 * T**2 - 6.2e-6 * T**3
        return math.radians((seconds % 86400.0) / 240.0)

    def points(self, altitude_m, position_m, t_s) -> np.ndarray:
        """NRLMSIS 2.1 mass density (kg/m^3) at arrays of altitudes (m), positions (m, inertial,
        ``(..., 3)``) and times after the epoch (s), all broadcast: plain NumPy, outside JAX."""
        pymsis = require_pymsis()
        h, R, t = np.broadcast_arrays(
            np.asarray(altitude_m, float)[..., None],
            np.asarray(position_m, float),
            np.asarray(t_s, float)[..., None],
        )
        h, t = h[..., 0].ravel(), t[..., 0].ravel()
        R = R.reshape(-1, 3)
        lon = np.degrees(np.arctan2(R[:, 1], R[:, 0]) - self.sidereal_angle0_rad - EARTH_ROTATION_RAD_S * t)
        lat = np.degrees(np.arcsin(R[:, 2] / np.linalg.norm(R, axis=1)))
        dates = np.datetime64(self.epoch_utc, "ms") + (t * 1e3).astype("timedelta64[ms]")
        n = len(h)
        out = pymsis.calculate(
            dates,
            (lon + 180.0) % 360.0 - 180.0,
            lat,
            h / 1e3,
            f107s=np.full(n, self.f107),
            f107as=np.full(n, self.f107a),
            aps=np.full((n, 7), self.ap),
            version=2.1,
        )
        return np.asarray(out[..., 0], float).reshape(np.shape(altitude_m) if np.ndim(altitude_m) else ())

    def density_kg_m3(self, altitude_m, position_m, t_s) -> Float[Array, ...]:
        """NRLMSIS 2.1 mass density at ``altitude_m`` (m), ``position_m`` (inertial, m) and
        ``t_s`` after the epoch (s), kg/m^3; its derivative the vertical one (module docstring)."""
        return msis_density(self, jnp.asarray(altitude_m, float), jnp.asarray(position_m, float), t_s)

    def describe(self) -> dict:
        """The atmosphere as plain JSON types (a dataset attribute, read back by `atmosphere_of`)."""
        return {
            "model": "nrlmsis",
            "epoch_utc": self.epoch_utc,
            "f107": self.f107,
            "f107a": self.f107a,
            "ap": self.ap,
        }


def callback_density(model: Msis, h, R, t):
    """`Msis.points` as a ``jax.pure_callback`` (batched by broadcasting)."""
    shape = jax.ShapeDtypeStruct(jnp.shape(h), jnp.float64)
    return jax.pure_callback(
        lambda h, R, t: model.points(h, R, t).astype(np.float64), shape, h, R, t, vmap_method="broadcast_all"
    )


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def msis_density(model: Msis, h, R, t):
    """`callback_density` with the vertical derivative as its JVP (module docstring)."""
    return callback_density(model, h, R, jnp.broadcast_to(jnp.asarray(t, float), jnp.shape(h)))


@msis_density.defjvp
def msis_density_jvp(model: Msis, primals, tangents):
    h, R, t = primals
    t = jnp.broadcast_to(jnp.asarray(t, float), jnp.shape(h))
    rho = callback_density(model, h, R, t)
    slope = (callback_density(model, h + 500.0, R, t) - callback_density(model, h - 500.0, R, t)) / 1e3
    return rho, slope * tangents[0]


ATMOSPHERES = ("exponential", "nrlmsis")


def atmosphere_of(described: dict) -> ExponentialAtmosphere | Msis:
    """The atmosphere that ``describe`` wrote (a dict of plain types, parsed, never evaluated)."""
    kind = described.get("model")
    if kind == "exponential":
        return ExponentialAtmosphere()
    if kind == "nrlmsis":
        return Msis(**{k: v for k, v in described.items() if k != "model"})
    raise ValueError(f"atmosphere model must be one of {ATMOSPHERES}, got {kind!r}")
