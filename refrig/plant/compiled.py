"""Compiled CasADi functions, cached on disk (the plant's, and nmpc's interval functions).

Building the plant's symbolic equations takes about a second and compiling them to C several
more; a process that finds them compiled already loads a shared library instead, in a few
milliseconds. Each family of compiled functions is a :class:`Kind` (the plant's is
:data:`PLANT`; a controller that compiles its own functions declares its own). One *artefact*
is a folder ``<cache>/<kind>/<key>/`` (``<cache>`` is ``$REFRIG_CACHE`` or ``~/.cache/refrig``)
holding:

* ``<library>-<hash>.so``: the C code that CasADi generates for the functions of one library
  of the kind (for the plant: one sample of the integrator, the right-hand side and its
  Jacobians, outputs, charge, cycle variables, validity), compiled by the system C compiler
  with :data:`CFLAGS` and the library's optimisation level;
* ``manifest.json``: what the key was made from, the versions of what made it (refrig,
  CasADi, the compiler), the SHA-256 of each library and of its C code, the names of the
  functions, the extra data the caller stored with them, and the SHA-256 of all of that
  (``manifest_sha256``), so that an edited manifest is found out like a damaged library. It
  is written last: an artefact without it is incomplete.

The key is the SHA-256 of everything the compiled code depends on (the caller passes its
sources, parameters and property fits; this module adds its format, the kind, the CasADi
version and the compiler flags), so a change of any of them makes a new artefact and never
reuses a stale one.

Safety: the code is generated and compiled in a temporary folder beside the artefacts
(``.build-<key>-<pid>-*``), removed on every exit (an error, a ``KeyboardInterrupt``, a
``SystemExit``: the compilers are stopped first, and the exception goes through), and moved
into place by one atomic rename, so a reader sees either no artefact or a complete one. A
temporary folder that a killed process left is removed by the next build once its process is
gone. Two processes that build the same artefact at once both end with a good one (the second
rename finds the first one's artefact, checks it and uses it). The compilers run as child
processes (never through C's ``system()``, which would hold off Ctrl-C until they finish).
The plant and nmpc make their cold builds in a child process (:func:`build_in_child`): the
symbolic equations, their Jacobians and their C code are long calls into CasADi's C++ library
during which Python cannot act on a Ctrl-C, so the process that the user interrupts only waits,
and kills the build process and its compilers at once, removing what they leave.

On loading, the manifest and its hash, the versions, the libraries' hashes and their functions
are checked; an artefact that is missing, unreadable, incomplete or wrong is (re)built, with
one warning line saying why. Compiled code is loaded only from a cache that no one else can
change: every folder from ``<cache>`` down to the artefact, and every file of it, must be owned
by this user and not writable by group or others (:func:`check_private`); the folders this
module creates are private (mode 700). An artefact that fails this check is rebuilt, and a
cache folder that fails it is not used (:func:`build` raises :class:`UnsafeCache`, and the
caller falls back to CasADi's interpreter).

``-fno-math-errno`` lets the compiler use the processor's square root instead of a library
call that sets ``errno``; it changes no result (IEEE square roots are exact), and the flags
leave out ``-ffast-math`` and ``-march=native``, which would (fused multiply-adds, reordered
sums): the compiled functions give the same numbers as CasADi's interpreter.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import traceback
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca

from refrig.errors import CacheWarning
from refrig.files import file_sha256

__all__ = ["CFLAGS", "FORMAT", "MANIFEST", "OPT", "PLANT", "Kind", "UnsafeCache",
           "artefact_key", "build", "build_in_child", "cache_root", "check_private",
           "keep_interrupts", "load", "private_folder", "sweep_stale_builds"]

#: Version of the artefact layout; a change makes every old artefact unused (2: the manifest
#: carries its own hash, the build folders the builder's process id).
FORMAT = 2
#: Flags of the C compiler for every library (see the module docstring for why these).
CFLAGS = ("-fno-math-errno", "-fPIC", "-shared")
MANIFEST = "manifest.json"


@dataclass(frozen=True)
class Kind:
    """One family of compiled functions: where its artefacts live and how they are compiled.

    Parameters
    ----------
    folder : str
        Subfolder of the cache (``<cache>/<folder>/<key>``).
    opt : dict
        Optimisation flag of the C compiler per library (library name -> e.g. ``"-O1"``); the
        functions are grouped into these libraries, compiled side by side.
    label : str
        What the warnings call an artefact ("compiled plant").
    owner : str
        Who the warnings come from (a module name).
    """

    folder: str
    opt: dict = field(hash=False)
    label: str
    owner: str


#: The plant's functions: "fast" holds what a simulation calls at every sample, "jacobians"
#: what Newton's method and the linearization call (their code is four times the size of the
#: right-hand side's, and optimising it would take most of a minute for little).
PLANT = Kind("plant", {"fast": "-O1", "jacobians": "-O0"}, "compiled plant", "refrig.plant")
#: Optimisation level per library of the plant (:data:`PLANT`).
OPT = PLANT.opt


class UnsafeCache(OSError):
    """A cache folder that someone else could change: no compiled code is loaded from it."""


def cache_root(kind: Kind = PLANT) -> Path:
    """Folder of the artefacts of ``kind``: ``<cache>/<kind.folder>`` (``<cache>/plant``)."""
    from refrig.plant.properties import cache_dir

    return cache_dir() / kind.folder


def artefact_key(parts: dict, kind: Kind = PLANT) -> str:
    """SHA-256 (hex) of ``parts`` (JSON-serializable) together with this module's settings."""
    full = {"parts": parts, "format": FORMAT, "kind": kind.folder, "casadi": ca.__version__,
            "cflags": CFLAGS, "opt": kind.opt}
    return hashlib.sha256(json.dumps(full, sort_keys=True).encode()).hexdigest()


def _refrig_version() -> str:
    from refrig import __version__

    return __version__


def _compiler() -> str | None:
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


# --- who may change the cache --------------------------------------------------------------

def _not_private(path: Path) -> str | None:
    """Why ``path`` could be changed by someone else (None if it cannot)."""
    try:
        st = os.lstat(path)
    except OSError as err:
        return f"{path} cannot be examined ({err.strerror or type(err).__name__})"
    if stat.S_ISLNK(st.st_mode):
        return f"{path} is a symbolic link"
    if st.st_uid != os.getuid():
        return f"{path} is owned by user id {st.st_uid}, not by this user ({os.getuid()})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        who = "group and others" if st.st_mode & stat.S_IWGRP and st.st_mode & stat.S_IWOTH \
            else "its group" if st.st_mode & stat.S_IWGRP else "others"
        return (f"{path} is writable by {who} (mode {stat.S_IMODE(st.st_mode):o}; "
                f"chmod go-w it)")
    return None


def check_private(path: Path, kind: Kind = PLANT) -> None:
    """Raise :class:`UnsafeCache` unless every folder from the cache down to ``path`` (a
    folder or file under :func:`cache_root`) is owned by this user and not writable by group
    or others.

    The folders above the cache are not checked: whoever can change them can only put there
    folders that this user does not own, which this check refuses.
    """
    from refrig.plant.properties import cache_dir

    top, path = cache_dir(), Path(path)
    try:
        rel = path.relative_to(top).parts
    except ValueError:
        raise UnsafeCache(f"{path} is not in the cache folder {top}") from None
    # the cache folder itself may be a symbolic link (REFRIG_CACHE pointing elsewhere): its
    # target is checked; below it, a symbolic link is refused
    chain = [top.resolve(), *(top.joinpath(*rel[:i]) for i in range(1, len(rel) + 1))]
    reasons = [_not_private(p) for p in chain]
    for reason in reasons:
        if reason is not None:
            raise UnsafeCache(f"compiled code is not loaded from a folder that others can "
                              f"change: {reason}")


def private_folder(path: Path) -> Path:
    """``path`` as a folder, its missing parts created private (mode 700, whatever the umask)."""
    path = Path(path)
    missing = []
    for p in (path, *path.parents):
        if p.exists():
            break
        missing.append(p)
    for p in reversed(missing):
        try:
            p.mkdir(mode=0o700)
        except FileExistsError:  # another process made it at the same time
            continue
        os.chmod(p, 0o700)
    if not path.is_dir():
        raise NotADirectoryError(f"{path} is not a folder")
    return path


# --- stale build folders -------------------------------------------------------------------

def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def sweep_stale_builds(root: Path) -> list[Path]:
    """Remove the build and set-aside folders (``.build-<key>-<pid>-*``, ``.bad-*``) under
    ``root`` whose process is gone (killed before it could clean up); returns them."""
    removed = []
    for p in [*Path(root).glob(".build-*"), *Path(root).glob(".bad-*")]:
        fields = p.name.split("-")  # the random part of a temporary name has no "-"
        pid = fields[2] if len(fields) == 4 else ""
        if not pid.isdigit() or not p.is_dir():
            continue
        if int(pid) != os.getpid() and not _alive(int(pid)):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


# --- loading -------------------------------------------------------------------------------

class _Bad(Exception):
    """An artefact that cannot be used (the message says why)."""


def _manifest_sha256(manifest: dict) -> str:
    """SHA-256 of everything a manifest carries except this hash itself."""
    body = {k: v for k, v in manifest.items() if k != "manifest_sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def _write_manifest(folder: Path, manifest: dict) -> None:
    manifest = {**manifest, "manifest_sha256": _manifest_sha256(manifest)}
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=1))
    os.chmod(folder / MANIFEST, 0o644)  # whatever the umask: writable by this user only


def _load_dir(folder: Path, key: str, names: tuple[str, ...], kind: Kind) -> tuple[dict, dict]:
    """Check the artefact in ``folder`` and load its functions; raise _Bad saying why not."""
    try:
        check_private(folder, kind)
        text = (folder / MANIFEST).read_text()
        check_private(folder / MANIFEST, kind)
    except FileNotFoundError:
        raise _Bad("incomplete (no manifest)") from None
    except UnsafeCache as err:
        raise _Bad(f"not private ({err})") from None
    except (OSError, UnicodeDecodeError) as err:
        raise _Bad(f"unreadable ({type(err).__name__})") from None
    try:
        manifest = json.loads(text)
    except json.JSONDecodeError as err:
        raise _Bad(f"unreadable ({type(err).__name__})") from None
    if not isinstance(manifest, dict):
        raise _Bad("unreadable (the manifest is not a table)")
    if manifest.get("manifest_sha256") != _manifest_sha256(manifest):
        raise _Bad("wrong (the manifest does not match its own hash: it was changed)")
    expected = {"format": FORMAT, "key": key, "refrig_version": _refrig_version(),
                "casadi_version": ca.__version__}
    for name, value in expected.items():
        if manifest.get(name) != value:
            raise _Bad(f"wrong ({name} is {manifest.get(name)!r}, expected {value!r})")
    libraries = manifest.get("libraries")
    if not isinstance(libraries, dict) or set(libraries) != set(kind.opt):
        raise _Bad("incomplete (the manifest lists no libraries)")
    where = {}
    for lib_entry in libraries.values():
        lib = folder / str(lib_entry.get("file", ""))
        if not lib.is_file() or lib.parent != folder:
            raise _Bad(f"incomplete (no library {lib.name})")
        try:
            check_private(lib, kind)
        except UnsafeCache as err:
            raise _Bad(f"not private ({err})") from None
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


def load(key: str, names: tuple[str, ...], kind: Kind = PLANT) -> tuple[dict, dict] | None:
    """The functions ``names`` and the stored extra data of artefact ``key``, or None.

    None, with one warning line saying why, when the artefact does not exist or cannot be used
    (the caller then builds it with :func:`build`); None without a warning when the cache
    folder itself could be changed by others (:func:`build` then says so). Removes the build
    folders that killed processes left (:func:`sweep_stale_builds`).
    """
    root = cache_root(kind)
    folder = root / key
    try:
        check_private(root if root.exists() else root.parent, kind)
    except UnsafeCache:
        return None
    if root.exists():
        sweep_stale_builds(root)
    if not folder.exists():
        warnings.warn(f"{kind.owner}: no {kind.label} in {folder} yet; compiling it (once, "
                      "up to a minute)", CacheWarning, stacklevel=3)
        return None
    try:
        return _load_dir(folder, key, names, kind)
    except _Bad as bad:
        warnings.warn(f"{kind.owner}: the {kind.label} in {folder} is {bad}; rebuilding it",
                      CacheWarning, stacklevel=3)
        return None


# --- building ------------------------------------------------------------------------------

def _compile(cc: str, tmp: Path, groups: dict, kind: Kind) -> None:
    """Generate the C code of every library in ``tmp`` and compile it there, the libraries
    side by side (the machine has at least two cores). The compilers are stopped (and waited
    for) if this is left by any exception, a KeyboardInterrupt or SystemExit included."""
    for lib, fs in groups.items():
        gen = ca.CodeGenerator(f"{lib}.c", {"with_header": False})
        for f in fs:
            gen.add(f)
        gen.generate(str(tmp) + os.sep)
    from refrig.processes import signals_deferred

    procs = []
    try:
        # Ctrl-C and SIGTERM wait until every compiler is started and listed: one that came
        # while Popen was starting a compiler would leave that compiler out of ``procs``, and
        # running after the clean-up
        with signals_deferred():
            for lib in groups:
                cmd = [cc, kind.opt[lib], *CFLAGS, str(tmp / f"{lib}.c"), "-o",
                       str(tmp / f"{lib}.so"), "-lm"]
                # in a process group of its own, so that stopping it stops the compiler proper
                # (cc1) that the driver started, too (in a build process, in that process's
                # group: the parent stops them all at once)
                procs.append(subprocess.Popen(cmd, stdout=subprocess.DEVNULL,
                                              stderr=subprocess.PIPE, text=True,
                                              start_new_session=not _IN_BUILD_PROCESS))
        for proc in procs:
            err = proc.communicate()[1]
            if proc.returncode != 0:
                raise RuntimeError(f"{cc} failed: {err.strip().splitlines()[-1:]}")
    finally:
        for proc in procs:  # interrupted: stop the compilers before removing their files
            if proc.returncode is not None:  # reaped: its group id may be someone else's now
                continue
            try:
                if _IN_BUILD_PROCESS:  # the parent kills the group (cc1 with it) after this
                    proc.kill()
                else:
                    os.killpg(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):  # the group is gone already
                pass
            proc.wait()


@contextmanager
def keep_interrupts():
    """A Ctrl-C during the block ends it in ``KeyboardInterrupt``, whatever a library did with it.

    CasADi polls Python's signals inside its long operations (building and differentiating the
    equations, generating code) and may turn the ``KeyboardInterrupt`` it receives into its own
    error or clear it; twice in CI a Ctrl-C 3 s into a cold ``refrig simulate --controller nmpc``
    was lost that way and the run went on. While the block runs, SIGINT also sets a flag, and
    the block ends in ``KeyboardInterrupt`` if the flag is set. Only in the main thread and only
    where SIGINT has Python's default handler (a pool worker that ignores it keeps ignoring it).
    The interruption still waits for CasADi's call to return (seconds, for a Jacobian of the
    plant's equations): :func:`build_in_child` does not, and this is for what runs in place.
    """
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return
    hit = []

    def interrupt(signum, frame):
        hit.append(signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, interrupt)
    try:
        yield
    except BaseException:
        if hit:  # the interruption, whatever the library turned it into
            raise KeyboardInterrupt from None
        raise
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if hit:
        raise KeyboardInterrupt


@contextmanager
def _sigterm_as_exit():
    """SIGTERM raises ``SystemExit(143)`` while a build runs, if nothing else handles it (a
    command line that handles it already keeps its own handler): the build is then cleaned up
    as after Ctrl-C, instead of the process dying with its compilers and temporary folder
    left behind. Only in the main thread (where Python runs signal handlers)."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL):
        yield
        return

    def terminate(signum, frame):
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def build(key: str, groups: dict[str, list[ca.Function]], extra: dict, parts: dict,
          finish=None, kind: Kind = PLANT) -> tuple[dict, dict]:
    """Generate C code for the functions, compile it and install it as artefact ``key``.

    ``groups`` maps each library of ``kind.opt`` to its functions; ``extra`` (JSON) is stored
    in the manifest, and so is what ``finish(functions)`` returns (a dict computed with the
    compiled functions before the artefact is installed, e.g. results worth keeping with
    them). Returns the loaded functions and the extra data as :func:`load` does. Raises
    RuntimeError or OSError if no compiler works or the cache cannot be written
    (:class:`UnsafeCache` if others could change it; the caller falls back to the
    interpreter); any other exception (a KeyboardInterrupt, a SystemExit) goes through, after
    the compilers are stopped and the temporary folder is removed. SIGTERM is one of them
    (``SystemExit(143)``) while the build runs, unless the program handles it already.
    """
    cc = _compiler()
    if cc is None:
        raise RuntimeError("no C compiler found (set CC, or install gcc)")
    if set(groups) != set(kind.opt):
        raise ValueError(f"groups must be {sorted(kind.opt)}, got {sorted(groups)}")
    root = cache_root(kind)
    if root.parent.exists():  # nothing is made in a cache that others can change
        check_private(root.parent, kind)
    check_private(private_folder(root), kind)
    sweep_stale_builds(root)
    with _sigterm_as_exit():
        return _build_in(root, key, groups, extra, parts, finish, kind, cc)


def _build_in(root: Path, key: str, groups: dict, extra: dict, parts: dict, finish, kind: Kind,
              cc: str) -> tuple[dict, dict]:
    """:func:`build`'s work in the private folder ``root``, with the C compiler ``cc``."""
    names = tuple(f.name() for fs in groups.values() for f in fs)
    final = root / key
    tmp = Path(tempfile.mkdtemp(prefix=f".build-{key[:12]}-{os.getpid()}-", dir=root))
    try:
        art = tmp / "artefact"
        art.mkdir(mode=0o700)
        _compile(cc, tmp, groups, kind)
        libraries = {}
        for lib, fs in groups.items():
            digest = file_sha256(tmp / f"{lib}.so")
            file = f"{lib}-{digest[:16]}.so"
            shutil.move(str(tmp / f"{lib}.so"), art / file)
            os.chmod(art / file, 0o755)
            libraries[lib] = {"file": file, "sha256": digest, "opt": kind.opt[lib],
                              "c_sha256": file_sha256(tmp / f"{lib}.c"),
                              "functions": [f.name() for f in fs]}
        version = subprocess.run([cc, "--version"], capture_output=True, text=True,
                                 check=False).stdout
        manifest = {
            "format": FORMAT, "key": key, "refrig_version": _refrig_version(),
            "casadi_version": ca.__version__,
            "compiler": version.splitlines()[0] if version else cc,
            "cflags": list(CFLAGS), "libraries": libraries, "extra": extra, "key_parts": parts,
        }
        _write_manifest(art, manifest)
        if finish is not None:
            funcs, _ = _load_dir(art, key, names, kind)
            manifest["extra"] = {**extra, **finish(funcs)}
            _write_manifest(art, manifest)
        try:
            os.rename(art, final)
        except OSError:
            # another process installed it first (or a bad one is in the way): use a good one,
            # replace a bad one
            try:
                return _load_dir(final, key, names, kind)
            except _Bad:
                aside = Path(tempfile.mkdtemp(prefix=f".bad-{key[:12]}-{os.getpid()}-",
                                              dir=root))
                try:
                    os.rename(final, aside / "old")
                except OSError:
                    pass
                os.rename(art, final)
                shutil.rmtree(aside, ignore_errors=True)
        return _load_dir(final, key, names, kind)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# --- building in a child process -----------------------------------------------------------

#: True in a process started by :func:`build_in_child` (which builds in place, not in a
#: grandchild, and leaves its compilers in its own process group).
_IN_BUILD_PROCESS = False

#: The build process: reads the parent's ``sys.path`` and then the job (two pickles) from
#: stdin, and writes the outcome (one pickle) to what was its stdout; anything else that writes
#: to stdout (a library) goes to stderr, which the parent reads.
_CHILD = ("import pickle, sys\nsys.path[:] = pickle.load(sys.stdin.buffer)\n"
          "import refrig.plant.compiled as c\nc._child_main()\n")


def _child_main() -> None:
    """The work of a build process (see ``_CHILD``)."""
    global _IN_BUILD_PROCESS
    _IN_BUILD_PROCESS = True
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides what a Ctrl-C does

    def terminate(signum, frame):
        raise SystemExit(128 + signum)

    # if the parent dies (killed: it would have killed this process itself), the kernel sends
    # SIGTERM, and the build stops its compilers and removes its folder on the way out
    signal.signal(signal.SIGTERM, terminate)
    from refrig.processes import die_with_parent

    die_with_parent(os.getppid(), signum=signal.SIGTERM)
    try:
        job, args = pickle.load(sys.stdin.buffer)
    except Exception as err:  # noqa: BLE001 - the parent builds in place instead
        pickle.dump(("unloadable", f"{type(err).__name__}: {err}", []), out)
        return
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            result = ("ok", job(*args))
        except Exception as err:  # noqa: BLE001 - raised again in the parent
            result = ("error", err, traceback.format_exc())
    result = (*result, [(w.category, str(w.message)) for w in caught])
    try:
        data = pickle.dumps(result)
    except Exception:  # noqa: BLE001 - an exception that does not pickle: its text
        data = pickle.dumps(("error", RuntimeError(str(result[1])), result[2], result[-1]))
    out.write(data)
    out.flush()


def _stop(proc: subprocess.Popen) -> None:
    """Kill a build process and everything it started, at once: SIGKILL to its process group
    (it leads one; its compilers are in it), then reap it. Nothing is asked of the process
    itself (one inside a long CasADi call could act on a signal only when the call returns,
    and a handler raising inside a library's callback prints an "Exception ignored" report);
    the caller removes the build folders it leaves."""
    if proc.returncode is None:  # not reaped: its group id is still its own
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
    proc.wait()


def build_in_child(job, args: tuple, kinds: tuple[Kind, ...] = (PLANT,)):
    """``job(*args)``, run in a child process that this one waits for; returns what it returns.

    For the cold builds of compiled functions: building a plant's symbolic equations,
    differentiating them and generating their C code are long calls into CasADi's C++ library,
    during which Python cannot act on a Ctrl-C (or on SIGTERM), and which may swallow the
    ``KeyboardInterrupt``. Here the parent only waits, so a Ctrl-C (or a SIGTERM that the
    program turns into an exception) takes effect at once: the child and its compilers are
    killed (SIGKILL to its process group), the build folders they leave under the caches of
    ``kinds`` are removed, and the exception goes on. ``job`` is a module-level function and
    ``args`` pickle (with this process's ``sys.path`` the child imports them); the job installs
    what it builds in the cache, where the caller then loads it. What the child prints to
    stderr is passed on when it is done.

    The child's warnings are issued again here, and an exception of the job is raised again
    here (with the child's traceback as a note). When the job cannot be sent (it does not
    pickle, or the child cannot import it) or this is a build process itself, the job runs in
    this process, under :func:`keep_interrupts`.

    Raises
    ------
    RuntimeError
        If the child dies without an answer (killed, or out of memory).
    """
    if not _IN_BUILD_PROCESS:
        try:
            payload = pickle.dumps(list(sys.path)) + pickle.dumps((job, args))
        except (pickle.PicklingError, AttributeError, TypeError):
            payload = None
        if payload is not None:
            result = _run_child(payload, kinds)
            if result is not None:
                return result[0]
    with keep_interrupts():
        return job(*args)


def _run_child(payload: bytes, kinds: tuple[Kind, ...]):
    """:func:`build_in_child`'s child: ``(what the job returned,)``, or None if the child
    could not load the job."""
    with _sigterm_as_exit():  # a SIGTERM (a pool ending its workers) stops the child, too
        proc = subprocess.Popen([sys.executable, "-c", _CHILD], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                start_new_session=True)
        try:
            out, err = proc.communicate(payload)
        except BaseException:
            _stop(proc)
            for kind in kinds:
                sweep_stale_builds(cache_root(kind))
            raise
    if err:  # what the child printed (a library's message), passed on once it is done
        sys.stderr.write(err.decode(errors="replace"))
    if not out:
        raise RuntimeError(f"the build process ended without an answer (exit code "
                           f"{proc.returncode})")
    try:
        result = pickle.loads(out)
    except Exception as err:  # noqa: BLE001 - e.g. an exception class that cannot be remade
        raise RuntimeError(f"the build process's answer cannot be read ({err})") from None
    for category, message in result[-1]:
        warnings.warn(message, category, stacklevel=4)
    if result[0] == "unloadable":
        return None
    if result[0] == "error":
        err = result[1]
        err.add_note(f"in the build process:\n{result[2]}")
        raise err
    return (result[1],)
