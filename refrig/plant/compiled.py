"""Compiled plant functions, cached on disk.

Building the plant's symbolic equations takes about a second and compiling them to C several
more; a process that finds them compiled already loads a shared library instead, in a few
milliseconds. One *artefact* is a folder ``<cache>/plant/<key>/`` (``<cache>`` is
``$REFRIG_CACHE`` or ``~/.cache/refrig``) holding:

* ``plant-<hash>.so``: the C code that CasADi generates for the plant's numerical functions
  (one sample of the integrator, the right-hand side and its Jacobians, outputs, charge, cycle
  variables, validity), compiled by the system C compiler with :data:`CFLAGS`;
* ``manifest.json``: what the key was made from, the versions of what made it (refrig,
  CasADi, the compiler), the SHA-256 of the library, the names of the functions, and the
  extra data the caller stored with them. It is written last: an artefact without it is
  incomplete.

The key is the SHA-256 of everything the compiled code depends on (the caller passes the
model's sources, parameters and property fits; this module adds its format, the CasADi
version and the compiler flags), so a change of any of them makes a new artefact and never
reuses a stale one.

Safety: the code is generated and compiled in a temporary folder beside the artefacts, removed
on every exit (an error, a ``KeyboardInterrupt``: it is never swallowed), and moved into place
by one atomic rename, so a reader sees either no artefact or a complete one. Two processes
that build the same artefact at once both end with a good one (the second rename finds the
first one's artefact, checks it and uses it). On loading, the manifest, the versions, the
library's hash and its functions are checked; an artefact that is missing, unreadable,
incomplete or wrong is (re)built, with one warning line saying why.

``-fno-math-errno`` lets the compiler use the processor's square root instead of a library
call that sets ``errno``; it changes no result (IEEE square roots are exact), and the flags
leave out ``-ffast-math`` and ``-march=native``, which would (fused multiply-adds, reordered
sums): the compiled functions give the same numbers as CasADi's interpreter.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

from refrig.errors import CacheWarning
from refrig.files import file_sha256

__all__ = ["CFLAGS", "FORMAT", "MANIFEST", "OPT", "artefact_key", "build", "cache_root", "load"]

#: Version of the artefact layout; a change makes every old artefact unused.
FORMAT = 1
#: Flags of the C compiler for every library (see the module docstring for why these).
CFLAGS = ("-fno-math-errno", "-fPIC", "-shared")
#: Optimisation level per library: "fast" holds what a simulation calls at every sample,
#: "jacobians" what Newton's method and the linearization call (their code is four times the
#: size of the right-hand side's, and optimising it would take most of a minute for little).
OPT = {"fast": "-O1", "jacobians": "-O0"}
MANIFEST = "manifest.json"


def cache_root() -> Path:
    """Folder of the compiled plant artefacts: ``<cache>/plant``."""
    from refrig.plant.properties import cache_dir

    return cache_dir() / "plant"


def artefact_key(parts: dict) -> str:
    """SHA-256 (hex) of ``parts`` (JSON-serializable) together with this module's settings."""
    full = {"parts": parts, "format": FORMAT, "casadi": ca.__version__, "cflags": CFLAGS,
            "opt": OPT}
    return hashlib.sha256(json.dumps(full, sort_keys=True).encode()).hexdigest()


def _refrig_version() -> str:
    from refrig import __version__

    return __version__


def _compiler() -> str | None:
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


class _Bad(Exception):
    """An artefact that cannot be used (the message says why)."""


def _load_dir(folder: Path, key: str, names: tuple[str, ...]) -> tuple[dict, dict]:
    """Check the artefact in ``folder`` and load its functions; raise _Bad saying why not."""
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except FileNotFoundError:
        raise _Bad("incomplete (no manifest)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise _Bad(f"unreadable ({type(err).__name__})") from None
    if not isinstance(manifest, dict):
        raise _Bad("unreadable (the manifest is not a table)")
    expected = {"format": FORMAT, "key": key, "refrig_version": _refrig_version(),
                "casadi_version": ca.__version__}
    for field, value in expected.items():
        if manifest.get(field) != value:
            raise _Bad(f"wrong ({field} is {manifest.get(field)!r}, expected {value!r})")
    libraries = manifest.get("libraries")
    if not isinstance(libraries, dict) or set(libraries) != set(OPT):
        raise _Bad("incomplete (the manifest lists no libraries)")
    where = {}
    for lib_entry in libraries.values():
        lib = folder / str(lib_entry.get("file", ""))
        if not lib.is_file() or lib.parent != folder:
            raise _Bad(f"incomplete (no library {lib.name})")
        if file_sha256(lib) != lib_entry.get("sha256"):
            raise _Bad(f"wrong (the content hash of {lib.name} does not match the manifest)")
        for name in lib_entry.get("functions", ()):
            where[name] = lib
    if sorted(where) != sorted(names):
        raise _Bad("wrong (it holds other functions)")
    funcs = {}
    for name in names:
        try:
            funcs[name] = ca.external(name, str(where[name]))
        except RuntimeError:
            raise _Bad(f"wrong (the library has no loadable function {name!r})") from None
    return funcs, manifest.get("extra", {})


def load(key: str, names: tuple[str, ...]) -> tuple[dict, dict] | None:
    """The functions ``names`` and the stored extra data of artefact ``key``, or None.

    None, with one warning line saying why, when the artefact does not exist or cannot be used;
    the caller then builds it with :func:`build`.
    """
    folder = cache_root() / key
    if not folder.exists():
        warnings.warn(f"refrig.plant: no compiled plant in {folder} yet; compiling it (once, "
                      "up to a minute)", CacheWarning, stacklevel=3)
        return None
    try:
        return _load_dir(folder, key, names)
    except _Bad as bad:
        warnings.warn(f"refrig.plant: the compiled plant in {folder} is {bad}; rebuilding it",
                      CacheWarning, stacklevel=3)
        return None


def build(key: str, groups: dict[str, list[ca.Function]], extra: dict, parts: dict,
          finish=None) -> tuple[dict, dict]:
    """Generate C code for the functions, compile it and install it as artefact ``key``.

    ``groups`` maps each library of :data:`OPT` to its functions; ``extra`` (JSON) is stored
    in the manifest, and so is what ``finish(functions)`` returns (a dict computed with the
    compiled functions before the artefact is installed, e.g. results worth keeping with
    them). Returns the loaded functions and the extra data as :func:`load` does. Raises RuntimeError or OSError if no compiler works or
    the cache cannot be written (the caller falls back to the interpreter); a KeyboardInterrupt
    goes through, after the compilers are stopped and the temporary folder is removed.
    """
    cc = _compiler()
    if cc is None:
        raise RuntimeError("no C compiler found (set CC, or install gcc)")
    if set(groups) != set(OPT):
        raise ValueError(f"groups must be {sorted(OPT)}, got {sorted(groups)}")
    root = cache_root()
    root.mkdir(parents=True, exist_ok=True)
    names = tuple(f.name() for fs in groups.values() for f in fs)
    final = root / key
    tmp = Path(tempfile.mkdtemp(prefix=f".build-{key[:12]}-", dir=root))
    procs = []
    try:
        art = tmp / "artefact"
        art.mkdir()
        for lib, fs in groups.items():
            gen = ca.CodeGenerator(f"{lib}.c", {"with_header": False})
            for f in fs:
                gen.add(f)
            gen.generate(str(tmp) + os.sep)
        # the libraries compile side by side (the machine has at least two cores)
        for lib in groups:
            cmd = [cc, OPT[lib], *CFLAGS, str(tmp / f"{lib}.c"), "-o", str(tmp / f"{lib}.so"),
                   "-lm"]
            procs.append(subprocess.Popen(cmd, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.PIPE, text=True))
        for proc in procs:
            err = proc.communicate()[1]
            if proc.returncode != 0:
                raise RuntimeError(f"{cc} failed: {err.strip().splitlines()[-1:]}")
        libraries = {}
        for lib, fs in groups.items():
            digest = file_sha256(tmp / f"{lib}.so")
            file = f"{lib}-{digest[:16]}.so"
            shutil.move(str(tmp / f"{lib}.so"), art / file)
            libraries[lib] = {"file": file, "sha256": digest, "opt": OPT[lib],
                              "functions": [f.name() for f in fs]}
        version = subprocess.run([cc, "--version"], capture_output=True, text=True,
                                 check=False).stdout
        manifest = {
            "format": FORMAT, "key": key, "refrig_version": _refrig_version(),
            "casadi_version": ca.__version__,
            "compiler": version.splitlines()[0] if version else cc,
            "cflags": list(CFLAGS), "libraries": libraries, "extra": extra, "key_parts": parts,
        }
        (art / MANIFEST).write_text(json.dumps(manifest, indent=1))
        if finish is not None:
            funcs, _ = _load_dir(art, key, names)
            manifest["extra"] = {**extra, **finish(funcs)}
            (art / MANIFEST).write_text(json.dumps(manifest, indent=1))
        try:
            os.rename(art, final)
        except OSError:
            # another process installed it first (or a bad one is in the way): use a good one,
            # replace a bad one
            try:
                return _load_dir(final, key, names)
            except _Bad:
                aside = Path(tempfile.mkdtemp(prefix=f".bad-{key[:12]}-", dir=root))
                try:
                    os.rename(final, aside / "old")
                except OSError:
                    pass
                os.rename(art, final)
                shutil.rmtree(aside, ignore_errors=True)
        return _load_dir(final, key, names)
    finally:
        for proc in procs:
            if proc.poll() is None:  # interrupted: stop the compiler before removing its files
                proc.kill()
                proc.wait()
        shutil.rmtree(tmp, ignore_errors=True)
