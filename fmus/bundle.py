"""The Python code inside each FMU, under names private to its sources, and the
byte-for-byte reproducible FMU archive (standard library only; build time).

pythonfmu 0.7's binary puts the FMU's ``resources/`` folder first on ``sys.path`` and
imports the module named in ``resources/slavemodule.txt``. Under their usual names the
bundled copies would lose to whatever the host process has already imported
(``pmarm_models`` of the harness or of another checkout, ``pythonfmu``, the
``trajectory_source`` of another build) and would shadow the host's own later imports.
So every bundled module gets a name derived from the hash of all bundled sources::

    _pmarm_<digest12>_models      the pmarm_models package
    _pmarm_<digest12>_fmus        the runtime modules of fmus (_slave, interface, parameters)
    _pmarm_<digest12>_pythonfmu   the pure-Python part of pythonfmu the slaves import
    _pmarm_<digest12>_<adapter>   the slave module (pmarm_plant, ...), in slavemodule.txt

and every absolute import of ``pmarm_models``, ``fmus`` and ``pythonfmu`` is rewritten
to those names (:func:`rewrite_imports`, token-exact, then checked on the syntax tree).
Units built from the same sources share their modules in a process (the same code), each
instantiation importing from the folders that exist then (:func:`fmus.unit_entry`); units
built from different sources never meet, and the host's modules are never used.
The interpreter needs nothing but its standard library.

:func:`write_fmu` writes an archive whose bytes depend only on its entries: fixed
timestamps and permissions, ``modelDescription.xml`` first, then the names sorted.
:func:`content_guid` derives the GUID from those entries.
"""
from __future__ import annotations

import ast
import hashlib
import io
import tokenize
import uuid
import zipfile
from pathlib import Path

from ._access import GUID_PLACEHOLDER

__all__ = [
    "BuildError", "PYTHONFMU_MODULES", "RUNTIME_MODULES", "source_paths", "source_files", "sources_digest",
    "module_names", "rewrite_imports", "bundle_entries", "write_fmu", "content_guid", "with_guid", "GUID_PLACEHOLDER",
]

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RUNTIME_MODULES = ("__init__.py", "_access.py", "_slave.py", "interface.py", "parameters.py", "path_csv.py")  # of fmus
RUNTIME_MODULES3 = ("_slave3.py",)  # of fmus, bundled in the FMI 3.0 editions only
#: pythonfmu's modules the slaves need (its __init__ imports builder, which needs osutil);
#: not __main__, csvbuilder (absolute imports) nor deploy (runs pip)
PYTHONFMU_MODULES = ("__init__.py", "_version.py", "builder.py", "default_experiment.py", "enums.py",
                     "fmi2slave.py", "logmsg.py", "osutil.py", "variables.py")
PACKAGES = ("pmarm_models", "fmus", "pythonfmu")  # the names that are made private
ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # the earliest date a zip entry can hold


class BuildError(RuntimeError):
    """An FMU could not be built; the message says which and why."""


def pythonfmu_dir() -> Path:
    """The installed pythonfmu package (found by its distribution, not by ``import``:
    a host that ran a stock pythonfmu FMU may import that FMU's copy under the name)."""
    from importlib import metadata

    try:
        dist = metadata.distribution("pythonfmu")
    except metadata.PackageNotFoundError:
        raise BuildError("pythonfmu is not installed (pip install pythonfmu==0.7.*)") from None
    if not dist.version.startswith("0.7."):
        raise BuildError(f"pythonfmu {dist.version} is installed, the build needs 0.7")
    return Path(dist.locate_file("pythonfmu")).resolve()


def pythonfmu3_dir() -> Path:
    """The installed pythonfmu3 package, whose library runs the FMI 3.0 editions (found by its
    distribution, not imported: none of its Python code is used)."""
    from importlib import metadata

    try:
        dist = metadata.distribution("pythonfmu3")
    except metadata.PackageNotFoundError:
        raise BuildError("pythonfmu3 is not installed (pip install pythonfmu3==0.3.4)") from None
    if not dist.version.startswith("0.3."):
        raise BuildError(f"pythonfmu3 {dist.version} is installed, the FMI 3.0 build needs 0.3")
    return Path(dist.locate_file("pythonfmu3")).resolve()


def source_paths(adapters: tuple[str, ...]) -> dict[str, Path]:
    """{"pmarm_models/x.py" | "fmus/x.py" | "pythonfmu/x.py": path} of everything bundled;
    ``adapters`` are script names in fmus/ (e.g. "pmarm_plant.py")."""
    paths = {f"pmarm_models/{p.name}": p for p in sorted((ROOT / "pmarm_models").glob("*.py"))}
    for name in (*RUNTIME_MODULES, *adapters):
        paths[f"fmus/{name}"] = HERE / name
    pf = pythonfmu_dir()
    for name in PYTHONFMU_MODULES:
        if not (pf / name).is_file():
            raise BuildError(f"pythonfmu at {pf} has no {name}: pythonfmu 0.7 is required")
        paths[f"pythonfmu/{name}"] = pf / name
    return paths


def source_files(adapters: tuple[str, ...]) -> dict[str, bytes]:
    """{"pmarm_models/x.py" | "fmus/x.py" | "pythonfmu/x.py": bytes} of everything bundled
    (:func:`source_paths`, read)."""
    return {name: p.read_bytes() for name, p in source_paths(adapters).items()}


def sources_digest(files: dict[str, bytes], extra: bytes = b"") -> str:
    """sha256 (hex) of the names and bytes of ``files``, then ``extra``."""
    h = hashlib.sha256()
    for name in sorted(files):
        data = files[name]
        h.update(f"{name}\0{len(data)}\0".encode())
        h.update(data)
    h.update(extra)
    return h.hexdigest()


def module_names(digest: str) -> dict[str, str]:
    """{"pmarm_models": "_pmarm_<d12>_models", "fmus": ..., "pythonfmu": ...}."""
    prefix = f"_pmarm_{digest[:12]}_"
    return {"pmarm_models": prefix + "models", "fmus": prefix + "fmus", "pythonfmu": prefix + "pythonfmu"}


def slave_module_name(digest: str, script: str) -> str:
    """The private top-level name of an adapter script (e.g. _pmarm_<d12>_pmarm_plant)."""
    return f"_pmarm_{digest[:12]}_{Path(script).stem}"


def _module_heads(source: str) -> list[tuple[int, int, str]]:
    """(row, col, name) of every NAME that starts an absolute module path in an import
    statement: ``import A.b, C`` gives A and C, ``from A.b import c`` gives A."""
    heads = []
    statement_start = True  # at the start of a (simple) statement
    mode = None  # "import" | "from" while inside such a statement
    expect = False  # the next NAME is the head of a module path
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type in (tokenize.NL, tokenize.COMMENT):
            continue
        if tok.type == tokenize.NAME and statement_start and tok.string in ("import", "from"):
            mode, expect = tok.string, True
        elif tok.type == tokenize.NAME and mode == "from" and tok.string == "import":
            mode, expect = None, False  # names imported from a module are not modules
        elif tok.type == tokenize.NAME and expect:
            heads.append((tok.start[0], tok.start[1], tok.string))
            expect = False
        elif tok.type == tokenize.OP and tok.string == "," and mode == "import":
            expect = True
        elif tok.type == tokenize.OP and tok.string == "." and expect:
            expect = False  # a relative import: from .x import y
        statement_start = tok.type in (tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT) or (
            tok.type == tokenize.OP and tok.string in (";", ":"))
        if tok.type == tokenize.NEWLINE:
            mode, expect = None, False
    return heads


def rewrite_imports(source: str, names: dict[str, str], origin: str = "<source>") -> str:
    """``source`` with each absolute import of a package in ``names`` pointed at its new
    name (only the module path of import statements changes; strings, comments and
    docstrings stay). BuildError if the result still refers to an old name (an import
    the rewrite cannot express, e.g. ``import fmus`` then ``fmus.x``)."""
    lines = source.splitlines(keepends=True)
    for row, col, name in sorted(_module_heads(source), reverse=True):
        if name in names:
            line = lines[row - 1]
            lines[row - 1] = line[:col] + names[name] + line[col + len(name):]
    result = "".join(lines)
    for node in ast.walk(ast.parse(result, origin)):
        if isinstance(node, ast.Import):
            bad = [a.name for a in node.names if a.name.split(".")[0] in names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            bad = [node.module] if node.module.split(".")[0] in names else []
        elif isinstance(node, ast.Name):
            bad = [node.id] if node.id in names else []
        else:
            continue
        if bad:
            raise BuildError(f"{origin}: line {node.lineno} still refers to {bad[0]!r} after the rewrite "
                             f"of {sorted(names)}; import names from the package instead (from X import y)")
    return result


# The slave module pythonfmu loads (resources/<slave module>.py): one statement that binds
# the bundled adapter, imported from the folders that exist at that instantiation
# (fmus.unit_entry); see fmus._slave.pythonfmu_entry for why it defines no class itself
# (pythonfmu 0.7 re-executes it at every fmi2Instantiate and leaks the classes it binds).
ENTRY_SOURCE = '''"""pythonfmu entry of {model}: the adapter is {fmus}.{stem}, bundled beside this file."""
__import__("{fmus}").unit_entry(globals(), "{fmus}.{stem}", "{model}", ("{models}", "{fmus}", "{pythonfmu}"))
'''


def bundle_entries(files: dict[str, bytes], digest: str, adapter: str, model: str,
                   entry_source: str = ENTRY_SOURCE) -> dict[str, bytes]:
    """{path inside the FMU: bytes}: the private packages and the private slave module that
    binds ``adapter``'s (a script of fmus/) class ``model``, with its name in
    resources/slavemodule.txt. Every unit carries the whole private fmus package (all the
    adapters): units of the same sources share it in a process, whichever loads first.
    ``entry_source``: the slave module's text (formatted with model, fmus and stem), the
    pythonfmu 0.7 one by default (fmus.build3 has the pythonfmu3 one)."""
    names = module_names(digest)
    out: dict[str, bytes] = {}
    for path, data in files.items():
        package, name = path.split("/", 1)
        text = rewrite_imports(data.decode("utf-8"), names, path)
        out[f"resources/{names[package]}/{name}"] = text.encode("utf-8")
    entry = entry_source.format(model=model, stem=Path(adapter).stem, models=names["pmarm_models"],
                                fmus=names["fmus"], pythonfmu=names["pythonfmu"])
    out[f"resources/{slave_module_name(digest, adapter)}.py"] = entry.encode("utf-8")
    out["resources/slavemodule.txt"] = slave_module_name(digest, adapter).encode()
    return out


def content_guid(entries: dict[str, bytes]) -> str:
    """A GUID from the archive's entries: every name and every byte (modelDescription.xml
    and the shim's marker holding GUID_PLACEHOLDER), so that any change of the content,
    the variables and value references included, gives another GUID."""
    h = hashlib.sha256(b"pmarm fmu guid 1\0")
    for name in sorted(entries):
        data = entries[name]
        h.update(f"{name}\0{len(data)}\0".encode())
        h.update(data)
    return str(uuid.UUID(bytes=h.digest()[:16], version=5))


def with_guid(entries: dict[str, bytes], guid: str, marker: str | None = None) -> dict[str, bytes]:
    """``entries`` with GUID_PLACEHOLDER replaced by ``guid`` in modelDescription.xml and in
    the ``guid=`` line of the shim's ``marker`` (if given: the GUID the shim checks)."""
    out = dict(entries)
    placeholder = f'guid="{GUID_PLACEHOLDER}"'.encode()
    if out["modelDescription.xml"].count(placeholder) != 1:
        raise BuildError("modelDescription.xml must hold the GUID placeholder once")
    out["modelDescription.xml"] = out["modelDescription.xml"].replace(placeholder, f'guid="{guid}"'.encode())
    if marker is not None:
        line = f"guid={GUID_PLACEHOLDER}\n".encode()
        if out[marker].count(line) != 1:
            raise BuildError(f"{marker} must hold the GUID placeholder once")
        out[marker] = out[marker].replace(line, f"guid={guid}\n".encode())
    return out


def write_fmu(path: Path, entries: dict[str, bytes], executables: frozenset[str] = frozenset()) -> Path:
    """The zip ``path`` with ``entries``: modelDescription.xml first, then sorted names,
    every date ZIP_DATE, mode 0644 (0755 for ``executables``), deflated."""
    order = sorted(entries, key=lambda n: (n != "modelDescription.xml", n))
    with zipfile.ZipFile(path, "w") as z:
        for name in order:
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.create_system = 3  # unix, so that the permissions below are read
            info.external_attr = (0o100755 if name in executables else 0o100644) << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, entries[name], compresslevel=9)
    return Path(path)
