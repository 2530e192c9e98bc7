"""Fast, differentiable refrigerant and secondary-fluid properties.

R404A properties come from CoolProp's Helmholtz-energy model (HEOS), sampled once on Chebyshev
nodes and fitted by Chebyshev polynomials. A fit is a sum of products of Chebyshev polynomials
built from ``+`` and ``*`` only, so the same code evaluates it on floats, NumPy arrays and CasADi
symbols: the plant's right-hand side is a CasADi expression, its exact Jacobians (the
linearization, Newton's method for steady states) come from automatic differentiation of the
fits, and no CoolProp call happens inside the ODE.

Single-phase fits use the coordinates ``s = ln(p / Pa)`` and a normalised distance from the
saturation line (``xi = (h - h_g(p)) / dh`` for vapour, ``(h_f(p) - h) / dh`` for liquid), so that
the fitted domain is a rectangle that hugs the dome. Outside a fit's rectangle the model is not
valid: :meth:`R404A.coordinate_ranges` gives the rectangles, and
:meth:`refrig.plant.model.Plant.check_state` names the quantity that leaves one.

CoolProp's values at the fits' nodes are stored in ``data/generated/properties``
(:data:`refrig.paths.PROPERTY_SAMPLES_FILE`, ``refrig data properties``, with the pinned
CoolProp), so that the fits, and every result, are the same whatever CoolProp is installed (a
newer CoolProp moves the saturation fits by about 1e-7 and J by about 1e-8); without that file
the installed CoolProp is sampled. The fits are cached as ``.npz`` under ``$REFRIG_CACHE``
(default ``~/.cache/refrig``), keyed by what they are made of (the samples' hash, or the CoolProp
version) and the fit settings; they rebuild in a few seconds when missing. The file
carries its format, the settings, the refrig version and a SHA-256 hash of its content, and is
verified on every load: a file that is unreadable, incomplete or altered is rebuilt with one
warning line (see ``_load_arrays``).

R404A is a near-azeotropic blend; CoolProp treats it as a pseudo-pure fluid with a small glide
(dew and bubble temperatures differ by about 0.7 K at evaporator pressures). Saturation
properties are taken on the bubble line for the liquid and on the dew line for the vapour; the
superheat is measured from the dew temperature, and the two-phase zone's temperature is the mean
of dew and bubble temperatures.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from refrig.files import write_bytes_atomic
from refrig.plant.signals import ZERO_CELSIUS_K

__all__ = [
    "AIR",
    "DH_LIQ_HIGH_J_KG",
    "DH_VAP_HIGH_J_KG",
    "DH_VAP_LOW_J_KG",
    "DS_VAP_HIGH_J_KGK",
    "FLUID",
    "GLYCOL",
    "P_AIR_PA",
    "P_HIGH_PA",
    "P_LOW_PA",
    "P_SATURATION_PA",
    "R404A",
    "CacheDamaged",
    "Cheb1D",
    "Cheb2D",
    "air_properties",
    "cache_dir",
    "coolprop_version",
    "fit_cache_path",
    "fit_samples",
    "glycol_properties",
    "r404a",
    "read_samples",
    "sample_coolprop",
    "samples_bytes",
    "samples_source",
    "secondary_properties",
    "stored_samples",
]

FLUID = "R404A"

#: Pressure ranges of the low-pressure (evaporator, suction) and high-pressure (condenser,
#: discharge, liquid line) fits, Pa. Chosen to cover the benchmark's input box with margin:
#: evaporating from about -50 to -15 °C, condensing from about 20 to 58 °C.
P_LOW_PA = (0.8e5, 4.0e5)
P_HIGH_PA = (9.0e5, 28.0e5)
#: Pressure range of the saturation fits (dew and bubble lines), Pa: both ranges and the gap.
P_SATURATION_PA = (P_LOW_PA[0], P_HIGH_PA[1])
#: Enthalpy spans of the single-phase fits, J/kg (about 60 K of superheat at suction, discharge
#: temperatures up to about 160 °C, 40 K of subcooling).
DH_VAP_LOW_J_KG = 60e3
DH_VAP_HIGH_J_KG = 150e3
DH_LIQ_HIGH_J_KG = 60e3
#: Entropy span of the discharge h(p, s) fit, J/(kg K).
DS_VAP_HIGH_J_KGK = 0.4e3

_DEG_SAT = 18
_DEG_2D = (10, 10)
_FIT_VERSION = 3


# --------------------------------------------------------------------------------------------
# Chebyshev fits that evaluate on floats, arrays and CasADi symbols
# --------------------------------------------------------------------------------------------
def _cheb_basis(t, degree):
    """T_0..T_degree at t (t already mapped to [-1, 1]), using only + and *."""
    basis = [1.0 + 0.0 * t, t]
    for _ in range(2, degree + 1):
        basis.append(2.0 * t * basis[-1] - basis[-2])
    return basis[: degree + 1]


@dataclass(frozen=True)
class Cheb1D:
    """f(x) = sum_i c_i T_i(2 (x - a)/(b - a) - 1) on [a, b]."""

    a: float
    b: float
    coef: np.ndarray

    def __call__(self, x):
        t = (2.0 * x - (self.a + self.b)) / (self.b - self.a)
        basis = _cheb_basis(t, len(self.coef) - 1)
        out = self.coef[0] * basis[0]
        for c, tb in zip(self.coef[1:], basis[1:]):
            out = out + float(c) * tb
        return out


@dataclass(frozen=True)
class Cheb2D:
    """f(x, y) = sum_ij c_ij T_i(tx) T_j(ty) on [ax, bx] x [ay, by]."""

    ax: float
    bx: float
    ay: float
    by: float
    coef: np.ndarray

    def __call__(self, x, y):
        tx = (2.0 * x - (self.ax + self.bx)) / (self.bx - self.ax)
        ty = (2.0 * y - (self.ay + self.by)) / (self.by - self.ay)
        bx = _cheb_basis(tx, self.coef.shape[0] - 1)
        by = _cheb_basis(ty, self.coef.shape[1] - 1)
        out = 0.0 * tx
        for i, bxi in enumerate(bx):
            row = 0.0 * ty
            for j, byj in enumerate(by):
                row = row + float(self.coef[i, j]) * byj
            out = out + bxi * row
        return out


def _nodes(a, b, n):
    """n Chebyshev points of the first kind mapped to [a, b] (the ends slightly inside)."""
    k = np.arange(n)
    t = np.cos(np.pi * (2 * k + 1) / (2 * n))[::-1]
    return 0.5 * (a + b) + 0.5 * (b - a) * t


def _fit1d(x, f, a, b, deg):
    t = (2 * x - (a + b)) / (b - a)
    return Cheb1D(a, b, np.polynomial.chebyshev.chebfit(t, f, deg))


def _fit2d(x, y, f, box, deg):
    ax, bx, ay, by = box
    tx = (2 * x - (ax + bx)) / (bx - ax)
    ty = (2 * y - (ay + by)) / (by - ay)
    V = np.polynomial.chebyshev.chebvander2d(tx.ravel(), ty.ravel(), deg)
    coef, *_ = np.linalg.lstsq(V, f.ravel(), rcond=None)
    return Cheb2D(ax, bx, ay, by, coef.reshape(deg[0] + 1, deg[1] + 1))


# --------------------------------------------------------------------------------------------
# Building the fits from CoolProp
# --------------------------------------------------------------------------------------------
def coolprop_version() -> str:
    """CoolProp's version, read from its package metadata: importing CoolProp takes seconds,
    and a process that finds the fits cached never needs it."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("CoolProp")
    except PackageNotFoundError:
        return "unknown"


def _settings() -> dict:
    return {
        "fluid": FLUID,
        "P_LOW_PA": P_LOW_PA,
        "P_HIGH_PA": P_HIGH_PA,
        "dh": (DH_VAP_LOW_J_KG, DH_VAP_HIGH_J_KG, DH_LIQ_HIGH_J_KG, DS_VAP_HIGH_J_KGK),
        "deg": (_DEG_SAT, _DEG_2D),
        "fit_version": _FIT_VERSION,
        "source": samples_source(),
    }


def cache_dir() -> Path:
    """Folder of refrig's caches (``$REFRIG_CACHE`` or ``~/.cache/refrig``).

    Raises
    ------
    ValueError
        If the path exists and is not a folder (one line naming ``REFRIG_CACHE``).
    """
    env = os.environ.get("REFRIG_CACHE")
    path = Path(env) if env else Path.home() / ".cache" / "refrig"
    if path.exists() and not path.is_dir():
        origin = f"REFRIG_CACHE={env}" if env else f"the cache folder {path}"
        raise ValueError(f"{origin}: is a file, expected a folder (point REFRIG_CACHE at a "
                         "folder, or unset it to use ~/.cache/refrig)")
    return path


#: Nodes of the samples: Chebyshev points in ln p for the saturation fits, and a grid of them
#: per single-phase fit.
_N_SAT = 80
_N_2D = 34


def sample_coolprop() -> dict[str, np.ndarray]:
    """The CoolProp values the fits are made of (about half a minute).

    Returns
    -------
    dict of str to numpy.ndarray
        By fit name (as the fits): the saturation values at ``_N_SAT`` Chebyshev nodes in ln p
        (K, J/kg, kg/m3, ln of kg/m3, J/(kg K)), and the single-phase values on grids of
        ``_N_2D`` x ``_N_2D`` nodes (ln p, normalised distance from saturation).
        :data:`refrig.paths.PROPERTY_SAMPLES_FILE` stores them (``refrig data properties``).
    """
    import CoolProp.CoolProp as CP

    AS = CP.AbstractState("HEOS", FLUID)
    samples: dict[str, np.ndarray] = {}
    s_lo, s_hi = np.log(P_LOW_PA), np.log(P_HIGH_PA)

    # Saturation over the whole pressure range (one fit each, smooth in ln p).
    sat = {k: [] for k in _SAT_KEYS}
    for s in _nodes(*np.log(P_SATURATION_PA), _N_SAT):
        p = np.exp(s)
        AS.update(CP.PQ_INPUTS, p, 0.0)
        sat["T_bub"].append(AS.T())
        sat["h_f"].append(AS.hmass())
        sat["rho_f"].append(AS.rhomass())
        AS.update(CP.PQ_INPUTS, p, 1.0)
        sat["T_dew"].append(AS.T())
        sat["h_g"].append(AS.hmass())
        sat["ln_rho_g"].append(np.log(AS.rhomass()))
        sat["s_g"].append(AS.smass())
    samples.update({f"sat_{k}": np.array(v) for k, v in sat.items()})

    def hg(p):
        AS.update(CP.PQ_INPUTS, p, 1.0)
        return AS.hmass(), AS.smass()

    def hf(p):
        AS.update(CP.PQ_INPUTS, p, 0.0)
        return AS.hmass()

    xi = _nodes(0.0, 1.0, _N_2D)
    for name, (srange, dh, sign) in _REGIONS.items():
        srange = {"lo": s_lo, "hi": s_hi}[srange]
        sn = _nodes(*srange, _N_2D)
        T = np.empty((_N_2D, _N_2D))
        lnrho = np.empty_like(T)
        ent = np.empty_like(T)
        for i, s in enumerate(sn):
            p = np.exp(s)
            h0 = hg(p)[0] if sign > 0 else hf(p)
            for j, x in enumerate(xi):
                AS.update(CP.HmassP_INPUTS, h0 + sign * x * dh, p)
                T[i, j], lnrho[i, j], ent[i, j] = AS.T(), np.log(AS.rhomass()), AS.smass()
        samples.update({f"{name}_T": T, f"{name}_ln_rho": lnrho, f"{name}_s": ent})

    # Discharge: h(p, s) on the high side, with eta = (s - s_g(p)) / ds.
    sn = _nodes(*s_hi, _N_2D)
    eta = _nodes(0.0, 1.0, _N_2D)
    H = np.empty((_N_2D, _N_2D))
    for i, s in enumerate(sn):
        p = np.exp(s)
        h_g, s_g = hg(p)
        for j, e in enumerate(eta):
            AS.update(CP.PSmass_INPUTS, p, s_g + e * DS_VAP_HIGH_J_KGK)
            H[i, j] = (AS.hmass() - h_g) / DH_VAP_HIGH_J_KG
    samples["vhi_h_of_s"] = H
    return samples


#: The single-phase regions: pressure range ("lo" or "hi"), enthalpy span (J/kg) and side of
#: the dome (+1 vapour, -1 liquid).
_REGIONS = {
    "vlo": ("lo", DH_VAP_LOW_J_KG, +1),
    "vhi": ("hi", DH_VAP_HIGH_J_KG, +1),
    "lhi": ("hi", DH_LIQ_HIGH_J_KG, -1),
}


def fit_samples(samples: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The fits (the arrays :class:`R404A` is made of) of :func:`sample_coolprop`'s values."""
    arrays: dict[str, np.ndarray] = {}
    s_all = tuple(np.log(P_SATURATION_PA))
    s_nodes = _nodes(*s_all, _N_SAT)
    for k in _SAT_KEYS:
        c = _fit1d(s_nodes, samples[f"sat_{k}"], *s_all, _DEG_SAT)
        arrays[f"sat_{k}"] = np.r_[c.a, c.b, c.coef]
    ranges = {"lo": np.log(P_LOW_PA), "hi": np.log(P_HIGH_PA)}
    xi = _nodes(0.0, 1.0, _N_2D)
    for name, (srange, _, _) in _REGIONS.items():
        srange = ranges[srange]
        S, X = np.meshgrid(_nodes(*srange, _N_2D), xi, indexing="ij")
        box = (*srange, 0.0, 1.0)
        for key in ("T", "ln_rho", "s"):
            c = _fit2d(S, X, samples[f"{name}_{key}"], box, _DEG_2D)
            arrays[f"{name}_{key}"] = np.r_[list(box), c.coef.ravel()]
    S, E = np.meshgrid(_nodes(*ranges["hi"], _N_2D), _nodes(0.0, 1.0, _N_2D), indexing="ij")
    box = (*ranges["hi"], 0.0, 1.0)
    c = _fit2d(S, E, samples["vhi_h_of_s"], box, _DEG_2D)
    arrays["vhi_h_of_s"] = np.r_[list(box), c.coef.ravel()]
    return arrays


def _build_arrays() -> dict[str, np.ndarray]:
    """The fits, made of the stored samples (:func:`stored_samples`) or, without them, of
    CoolProp's values sampled now."""
    stored = stored_samples()
    return fit_samples(stored if stored is not None else sample_coolprop())


#: Format of the fit cache file; bumped when its layout changes.
_CACHE_FORMAT = 2
#: Entry of the cache file holding the JSON metadata (format, settings, content hash).
_META = "_meta"
#: Length of every cached array: a 1-D fit (a, b and the coefficients) or a 2-D one (box and
#: coefficients), by name.
_SAT_KEYS = ("T_bub", "T_dew", "h_f", "h_g", "rho_f", "ln_rho_g", "s_g")
_EXPECTED_SIZES = {
    **{f"sat_{k}": 2 + _DEG_SAT + 1 for k in _SAT_KEYS},
    **{f"{r}_{q}": 4 + (_DEG_2D[0] + 1) * (_DEG_2D[1] + 1)
       for r in ("vlo", "vhi", "lhi") for q in ("T", "ln_rho", "s")},
    "vhi_h_of_s": 4 + (_DEG_2D[0] + 1) * (_DEG_2D[1] + 1),
}


class CacheDamaged(ValueError):
    """A cache file that is unreadable, incomplete or does not match its content hash."""


def _content_hash(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k], dtype=np.float64)
        h.update(f"{k}:{a.shape}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _metadata(settings: dict, arrays: dict[str, np.ndarray]) -> dict:
    from refrig import __version__

    return {"format": _CACHE_FORMAT, "settings": settings, "refrig": __version__,
            "sha256": _content_hash(arrays)}


def _encode(arrays: dict[str, np.ndarray], settings: dict) -> bytes:
    import io

    buf = io.BytesIO()
    meta = json.dumps(_metadata(settings, arrays), sort_keys=True)
    np.savez(buf, **arrays, **{_META: np.array(meta)})
    return buf.getvalue()


def _read_fits(path: Path, settings: dict) -> dict[str, np.ndarray]:
    """The arrays of a fit cache file, verified; raises :class:`CacheDamaged` saying why."""
    return _read_npz(path, settings, {k: (n,) for k, n in _EXPECTED_SIZES.items()},
                     _CACHE_FORMAT)


def _read_npz(path: Path, settings: dict, shapes: dict[str, tuple[int, ...]],
              fmt: int) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` with a metadata entry (format, settings, content hash),
    verified against ``settings``, the arrays' ``shapes`` and the format ``fmt``."""
    try:
        with np.load(path, allow_pickle=False) as data:
            files = set(data.files)
            arrays = {k: np.array(data[k]) for k in files}
    except Exception as exc:
        raise CacheDamaged(f"unreadable ({type(exc).__name__})") from exc
    try:
        meta = json.loads(str(arrays.pop(_META)))
    except (KeyError, ValueError) as exc:
        raise CacheDamaged("without its metadata (written by an older refrig)") from exc
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        raise CacheDamaged("of another cache format")
    if json.loads(json.dumps(settings)) != meta.get("settings"):
        raise CacheDamaged("built with other settings")
    if set(arrays) != set(shapes):
        raise CacheDamaged("incomplete (fits missing or extra)")
    for k, a in arrays.items():
        if a.dtype != np.float64 or a.shape != shapes[k] or not np.all(np.isfinite(a)):
            raise CacheDamaged(f"wrong in {k} (shape, type or non-finite values)")
    if _content_hash(arrays) != meta.get("sha256"):
        raise CacheDamaged("altered (its content does not match its hash)")
    return arrays


# --------------------------------------------------------------------------------------------
# The stored samples: the fits' inputs, the same whatever CoolProp is installed
# --------------------------------------------------------------------------------------------
#: Format of the samples file; bumped when its layout changes.
_SAMPLES_FORMAT = 1


def _samples_settings() -> dict:
    """What the samples depend on besides CoolProp (whose version the file records)."""
    return {"fluid": FLUID, "P_LOW_PA": P_LOW_PA, "P_HIGH_PA": P_HIGH_PA,
            "dh": (DH_VAP_LOW_J_KG, DH_VAP_HIGH_J_KG, DH_LIQ_HIGH_J_KG, DS_VAP_HIGH_J_KGK),
            "nodes": (_N_SAT, _N_2D)}


def _sample_shapes() -> dict[str, tuple[int, ...]]:
    return {**{f"sat_{k}": (_N_SAT,) for k in _SAT_KEYS},
            **{f"{r}_{q}": (_N_2D, _N_2D) for r in _REGIONS for q in ("T", "ln_rho", "s")},
            "vhi_h_of_s": (_N_2D, _N_2D)}


def samples_bytes(samples: dict[str, np.ndarray]) -> bytes:
    """:func:`sample_coolprop`'s values as the stored file: an ``.npz`` (uncompressed, entry
    dates fixed, so its bytes depend on the values only) with a metadata entry (the format, the
    settings, CoolProp's version, the content's SHA-256)."""
    import io
    import zipfile

    meta = {"format": _SAMPLES_FORMAT, "settings": _samples_settings(),
            "coolprop": coolprop_version(), "sha256": _content_hash(samples)}
    entries = {**samples, _META: np.array(json.dumps(meta, sort_keys=True))}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for name in sorted(entries):
            npy = io.BytesIO()
            np.lib.format.write_array(npy, np.asarray(entries[name]), allow_pickle=False)
            z.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0)),
                       npy.getvalue())
    return buf.getvalue()


def read_samples(path: str | Path) -> dict[str, np.ndarray]:
    """The samples of a file :func:`samples_bytes` wrote, verified.

    Raises
    ------
    CacheDamaged
        If it is unreadable, of another format or settings, incomplete, or altered.
    """
    return _read_npz(Path(path), _samples_settings(), _sample_shapes(), _SAMPLES_FORMAT)


def stored_samples() -> dict[str, np.ndarray] | None:
    """The samples of :data:`refrig.paths.PROPERTY_SAMPLES_FILE` (in a wheel too), or None
    when there is no such file or it does not verify (one warning line: the fits are then made
    of CoolProp's values, sampled now)."""
    from refrig.errors import CacheWarning, warn
    from refrig.paths import PROPERTY_SAMPLES_FILE

    if not PROPERTY_SAMPLES_FILE.is_file():
        return None
    try:
        return read_samples(PROPERTY_SAMPLES_FILE)
    except CacheDamaged as exc:
        warn(f"the stored property samples {PROPERTY_SAMPLES_FILE} are {exc}; sampling CoolProp "
             "instead (`refrig data properties` rewrites them)", CacheWarning)
        return None


def samples_source() -> str:
    """What the fits are made of, for their cache key: the stored samples (their SHA-256) or,
    without them, CoolProp (its version)."""
    from refrig.files import file_sha256
    from refrig.paths import PROPERTY_SAMPLES_FILE

    if PROPERTY_SAMPLES_FILE.is_file():
        return f"samples {file_sha256(PROPERTY_SAMPLES_FILE)}"
    return f"CoolProp {coolprop_version()}"


def fit_cache_path() -> Path:
    """Path of the property-fit cache file for the current settings and CoolProp version."""
    # the format is part of the name, so that an older refrig sharing the folder never meets a
    # file it cannot read (and this one never meets the older format)
    text = json.dumps({**_settings(), "cache_format": _CACHE_FORMAT}, sort_keys=True)
    return cache_dir() / f"r404a-fits-{hashlib.sha256(text.encode()).hexdigest()[:16]}.npz"


def _load_arrays() -> dict[str, np.ndarray]:
    """The fits: read from the cache and verified, or built (and cached) when missing or bad.

    A missing cache file is built with one warning line (it takes up to half a minute); one
    that is unreadable, incomplete, of another format or settings, or whose content does not
    match the hash it carries is rebuilt with one warning line. Written
    atomically, so two processes building at once both end with a good file.
    """
    from refrig.errors import CacheWarning, warn

    settings = _settings()
    path = fit_cache_path()
    if path.exists():
        try:
            return _read_fits(path, settings)
        except CacheDamaged as exc:
            warn(f"property-fit cache {path} is {exc}; rebuilding it", CacheWarning)
    else:
        warn(f"no property-fit cache {path} yet; building it from the stored samples, or "
             "from CoolProp without them (once, up to half a minute)", CacheWarning)
    arrays = _build_arrays()
    try:
        from refrig.plant.compiled import private_folder

        private_folder(path.parent)
        write_bytes_atomic(_encode(arrays, settings), path)
    except (OSError, ValueError) as exc:
        warn(f"cannot write the property-fit cache {path} ({exc}); using the fits without "
             "caching them", CacheWarning)
    return arrays


def _c1(arr):
    return Cheb1D(float(arr[0]), float(arr[1]), np.asarray(arr[2:]))


def _c2(arr):
    box = [float(v) for v in arr[:4]]
    return Cheb2D(*box, np.asarray(arr[4:]).reshape(_DEG_2D[0] + 1, _DEG_2D[1] + 1))


class R404A:
    """R404A properties as differentiable functions of pressure (Pa) and enthalpy (J/kg).

    Every method accepts floats, NumPy arrays or CasADi symbols and returns the same kind.
    """

    def __init__(self):
        a = _load_arrays()
        #: SHA-256 of the fit coefficients (what a compiled plant depends on)
        self.fingerprint = hashlib.sha256(
            b"".join(k.encode() + np.ascontiguousarray(a[k], dtype="<f8").tobytes()
                     for k in sorted(a))).hexdigest()
        self._sat = {k[4:]: _c1(v) for k, v in a.items() if k.startswith("sat_")}
        self._2d = {k: _c2(v) for k, v in a.items() if not k.startswith("sat_")}

    # -- saturation -------------------------------------------------------------------------
    def T_bubble_K(self, p):
        return self._sat["T_bub"](_ln(p))

    def T_dew_K(self, p):
        return self._sat["T_dew"](_ln(p))

    def T_two_phase_K(self, p):
        """Mean of bubble and dew temperatures: the two-phase zone's temperature."""
        s = _ln(p)
        return 0.5 * (self._sat["T_bub"](s) + self._sat["T_dew"](s))

    def h_f_J_kg(self, p):
        return self._sat["h_f"](_ln(p))

    def h_g_J_kg(self, p):
        return self._sat["h_g"](_ln(p))

    def rho_f_kg_m3(self, p):
        return self._sat["rho_f"](_ln(p))

    def rho_g_kg_m3(self, p):
        return _exp(self._sat["ln_rho_g"](_ln(p)))

    def s_g_J_kgK(self, p):
        return self._sat["s_g"](_ln(p))

    # -- single phase -----------------------------------------------------------------------
    def _xi_vap(self, p, h, dh):
        return (h - self.h_g_J_kg(p)) / dh

    def _xi_liq(self, p, h):
        return (self.h_f_J_kg(p) - h) / DH_LIQ_HIGH_J_KG

    def T_vap_low_K(self, p, h):
        """Superheated-vapour temperature on the low-pressure side."""
        return self._2d["vlo_T"](_ln(p), self._xi_vap(p, h, DH_VAP_LOW_J_KG))

    def rho_vap_low_kg_m3(self, p, h):
        return _exp(self._2d["vlo_ln_rho"](_ln(p), self._xi_vap(p, h, DH_VAP_LOW_J_KG)))

    def s_vap_low_J_kgK(self, p, h):
        return self._2d["vlo_s"](_ln(p), self._xi_vap(p, h, DH_VAP_LOW_J_KG))

    def T_vap_high_K(self, p, h):
        return self._2d["vhi_T"](_ln(p), self._xi_vap(p, h, DH_VAP_HIGH_J_KG))

    def rho_vap_high_kg_m3(self, p, h):
        return _exp(self._2d["vhi_ln_rho"](_ln(p), self._xi_vap(p, h, DH_VAP_HIGH_J_KG)))

    def h_vap_high_from_s_J_kg(self, p, s):
        """Enthalpy of superheated vapour at high pressure p and entropy s (isentropic discharge)."""
        eta = (s - self.s_g_J_kgK(p)) / DS_VAP_HIGH_J_KGK
        return self.h_g_J_kg(p) + DH_VAP_HIGH_J_KG * self._2d["vhi_h_of_s"](_ln(p), eta)

    def T_liq_high_K(self, p, h):
        """Subcooled-liquid temperature on the high-pressure side."""
        return self._2d["lhi_T"](_ln(p), self._xi_liq(p, h))

    def rho_liq_high_kg_m3(self, p, h):
        return _exp(self._2d["lhi_ln_rho"](_ln(p), self._xi_liq(p, h)))

    # -- validity ---------------------------------------------------------------------------
    @staticmethod
    def coordinate_ranges() -> dict[str, tuple[float, float]]:
        """Allowed range of each fit coordinate, in the order refrig.plant.model checks them."""
        return {
            "evaporating pressure (bar)": (P_LOW_PA[0] / 1e5, P_LOW_PA[1] / 1e5),
            "condensing pressure (bar)": (P_HIGH_PA[0] / 1e5, P_HIGH_PA[1] / 1e5),
            "suction superheat coordinate": (0.0, 1.0),
            "discharge superheat coordinate": (0.0, 1.0),
            "subcooling coordinate": (0.0, 1.0),
            "discharge entropy coordinate": (0.0, 1.0),
        }


def _ln(x):
    if isinstance(x, (float, int, np.ndarray, np.floating)):
        return np.log(x)
    import casadi as ca

    return ca.log(x)


def _exp(x):
    if isinstance(x, (float, int, np.ndarray, np.floating)):
        return np.exp(x)
    import casadi as ca

    return ca.exp(x)


_R404A: R404A | None = None


def r404a() -> R404A:
    """The shared R404A property object (fits loaded from the cache or built once)."""
    global _R404A
    if _R404A is None:
        _R404A = R404A()
    return _R404A


# --------------------------------------------------------------------------------------------
# Secondary fluxes
# --------------------------------------------------------------------------------------------
#: The evaporator's secondary flux: propylene glycol and water at 50 % mass fraction, which
#: freezes near -32 °C, about 10 K below the coldest glycol temperature of the scenario.
GLYCOL = "INCOMP::MPG-50%"
AIR = "Air"
P_AIR_PA = 101325.0


#: A child process that evaluates CoolProp's PropsSI for the calls it reads (JSON) and prints the
#: values as hexadecimal floats (exact).
_PROPS_CHILD = ("import json, sys\nimport CoolProp.CoolProp as CP\n"
                "print(json.dumps([CP.PropsSI(*c).hex() for c in json.loads(sys.stdin.read())]))")


def _props_si(calls: list[tuple]) -> list[float]:
    """CoolProp's ``PropsSI(*call)`` for every call.

    Importing CoolProp takes seconds in one call into its C++ library, during which Python
    cannot act on Ctrl-C. Unless CoolProp is imported already, the values are computed in a
    child process, which this one waits for interruptibly (and stops on any exception): a
    Ctrl-C while the plant's equations are first built takes effect at once. The values come
    back as hexadecimal floats: the same numbers as in this process.
    """
    if "CoolProp.CoolProp" in sys.modules:
        import CoolProp.CoolProp as CP

        return [CP.PropsSI(*c) for c in calls]
    proc = subprocess.Popen([sys.executable, "-c", _PROPS_CHILD], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out, err = proc.communicate(json.dumps(calls))
    finally:
        if proc.returncode is None:
            proc.kill()
            proc.wait()
    if proc.returncode != 0:
        raise RuntimeError(f"CoolProp failed in a child process: {err.strip().splitlines()[-1:]}")
    return [float.fromhex(v) for v in json.loads(out)]


def secondary_properties(T_glycol_C: float = -21.0, p_glycol_Pa: float = 2e5,
                         T_air_C: float = 30.0) -> tuple[dict[str, float], dict[str, float]]:
    """:func:`glycol_properties` and :func:`air_properties` together (one CoolProp session)."""
    Tg, Ta = T_glycol_C + ZERO_CELSIUS_K, T_air_C + ZERO_CELSIUS_K
    cp_g, rho_g, T_fr, cp_a, rho_a = _props_si([
        ("C", "T", Tg, "P", p_glycol_Pa, GLYCOL), ("D", "T", Tg, "P", p_glycol_Pa, GLYCOL),
        ("T_freeze", "T", Tg, "P", p_glycol_Pa, GLYCOL),
        ("C", "T", Ta, "P", P_AIR_PA, AIR), ("D", "T", Ta, "P", P_AIR_PA, AIR)])
    return ({"cp_J_kgK": cp_g, "rho_kg_m3": rho_g, "T_freeze_C": T_fr - ZERO_CELSIUS_K},
            {"cp_J_kgK": cp_a, "rho_kg_m3": rho_a})


def glycol_properties(T_C: float = -21.0, p_Pa: float = 2e5) -> dict[str, float]:
    """Specific heat (J/(kg K)), density (kg/m3) and freezing point (°C) of the glycol."""
    return secondary_properties(T_glycol_C=T_C, p_glycol_Pa=p_Pa)[0]


def air_properties(T_C: float = 30.0) -> dict[str, float]:
    """Specific heat (J/(kg K)) and density (kg/m3) of dry air at 1.01325 bar."""
    return secondary_properties(T_air_C=T_C)[1]
