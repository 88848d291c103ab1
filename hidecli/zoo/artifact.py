"""The artifact: one safetensors file per trained layer, self-describing through its metadata.

File format `hide-artifact/1.0` (documented in zoo/README.md):

* A plain safetensors file (8-byte little-endian header length, JSON header, raw little-endian tensor
  bytes). Loading parses it with `safetensors` only: nothing is unpickled, no code runs.
* The header's `__metadata__` (string -> string, as safetensors requires) holds one key per field of
  `ArtifactMeta`. Text fields are stored as they are; numbers and objects are stored as JSON text.
* `checksum` is `sha256:<hex>` over the tensors, defined canonically (independent of the header's byte
  layout and of the metadata): sha256 of the bytes `hide-tensors/1\\n`, then for every tensor in sorted
  name order the line `{"dtype":D,"name":N,"shape":[...]}\\n` (compact JSON, sorted keys, ASCII) followed by
  the tensor's raw bytes as stored in the file. `tensor_checksum` computes it from torch tensors too.
* Format versions are `MAJOR.MINOR`. A reader refuses another major version; a newer minor loads with an
  `ArtifactFormatWarning` (its unknown fields are kept in `ArtifactMeta.extra`).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import platform
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, Sequence

from hidecli.errors import ArtifactError
from hidecli.fileio import atomic_write_bytes
from hidecli.zoo.interface import KINDS, ControllerInterface, PlannerInterface, interface_from_dict, interface_to_dict

if TYPE_CHECKING:  # torch is imported only where tensors are made
    import torch

    from hidecli.zoo.refs import Resolved

FORMAT_NAME = "hide-artifact"
FORMAT_MAJOR = 1
FORMAT_MINOR = 0
FORMAT = f"{FORMAT_NAME}/{FORMAT_MAJOR}.{FORMAT_MINOR}"
_FORMAT_RE = re.compile(r"^hide-artifact/(\d+)\.(\d+)$")
_AGENT_RE = re.compile(r"^[a-z][a-z0-9_]*$")
_CHECKSUM_RE = re.compile(r"^sha256:[0-9a-f]{64}$")
_MAX_HEADER = 100_000_000

# safetensors dtype -> bytes per element
DTYPE_SIZES = {"BOOL": 1, "U8": 1, "I8": 1, "F8_E5M2": 1, "F8_E4M3": 1, "I16": 2, "U16": 2, "F16": 2,
               "BF16": 2, "I32": 4, "U32": 4, "F32": 4, "I64": 8, "U64": 8, "F64": 8}


class ArtifactFormatWarning(UserWarning):
    """An artifact was written by a newer hide (newer minor format version); it loads, extra fields ignored."""


def software_versions() -> dict[str, str]:
    """Versions of hide and what it runs on, as recorded in every artifact (`software`)."""
    from importlib import metadata

    from hidecli import __version__

    out = {"hide": __version__, "python": platform.python_version()}
    for dist in ("torch", "mujoco", "numpy", "safetensors", "gymnasium"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")


@dataclass
class ArtifactMeta:
    """Everything an artifact says about itself. Trainers fill the fields without defaults."""

    kind: str
    """"planner" or "controller"."""
    agent: str
    """Agent it was trained on: ant, ball, arm, reacher."""
    version: int
    """Zoo version (1, 2, ...): a retrained layer is a new version."""
    interface: dict[str, Any]
    """The seam: a `ControllerInterface`/`PlannerInterface` (or its dict), see hidecli.zoo.interface."""
    env_id: str
    """Versioned Gymnasium id of the environment it was trained in, e.g. "hide/AntMaze-v0"."""
    trained_on: str
    """Layout (or layout set) it was trained on, e.g. "complex-training", "empty-8x8", "random-500.jsonl"."""
    training_command: str
    """The command line that produced it (reproduces it from scratch)."""
    config: dict[str, Any]
    """The training configuration dataclass, as JSON."""
    seed: int
    """Training seed."""
    steps: int
    """Environment (atomic) steps of training."""
    episodes: int
    """Training episodes."""
    wall_clock_s: float
    """Training wall-clock time in seconds."""
    evaluation: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Per layout: {"success_rate": r in [0, 1], "episodes": N, ...optional "successes", "std", "planner"...}."""
    software: dict[str, str] = field(default_factory=software_versions)
    """Versions of hide, torch, mujoco, numpy, python... (filled automatically)."""
    created: str = ""
    """UTC time of saving (filled by save_artifact)."""
    description: str = ""
    """Free text (optional)."""
    format: str = FORMAT
    checksum: str = ""
    """sha256 of the tensors (filled by save_artifact)."""
    extra: dict[str, str] = field(default_factory=dict)
    """Metadata keys this hide does not know (from a newer minor format), verbatim."""

    def __post_init__(self) -> None:
        if isinstance(self.interface, (ControllerInterface, PlannerInterface)):
            self.interface = interface_to_dict(self.interface)

    @property
    def iface(self) -> ControllerInterface | PlannerInterface:
        """The interface, parsed and validated."""
        return interface_from_dict(self.kind, self.interface)

    @property
    def env_version(self) -> int | None:
        """The version number of `env_id` ("hide/AntMaze-v0" -> 0)."""
        m = re.search(r"-v(\d+)$", self.env_id)
        return int(m.group(1)) if m else None

    @property
    def name(self) -> str:
        """Zoo file stem and display name: "ant-planner-v1-seed0"."""
        return f"{self.agent}-{self.kind}-v{self.version}-seed{self.seed}"

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "extra"}
        if self.extra:
            d["extra"] = dict(self.extra)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ArtifactMeta:
        """Build from a plain dict (what a trainer may pass to save_artifact); unknown keys are an error."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ArtifactError(f"artifact metadata: unknown field '{unknown[0]}' (known: {', '.join(sorted(names))})")
        missing = [n for n in _REQUIRED if n not in d and n not in _FILLED_BY_SAVE and n not in _DEFAULTED]
        if missing:
            raise ArtifactError(f"artifact metadata: missing field '{missing[0]}'")
        return cls(**dict(d))

    # -- the on-disk form ------------------------------------------------------------------------

    def to_metadata(self) -> dict[str, str]:
        md: dict[str, str] = {}
        for name in _STR_FIELDS + _JSON_FIELDS:
            v = getattr(self, name)
            if name in _OPTIONAL and not v:
                continue
            md[name] = v if name in _STR_FIELDS else json.dumps(v, sort_keys=True, separators=(",", ":"))
        md.update(self.extra)
        return md

    @classmethod
    def from_metadata(cls, md: Mapping[str, str], where: str) -> ArtifactMeta:
        fmt = md.get("format")
        if fmt is None:
            raise ArtifactError(f"{where}: missing field 'format' (a safetensors file, but not a hide artifact)")
        check_format(fmt, where)
        for name in _REQUIRED:
            if name not in md:
                raise ArtifactError(f"{where}: missing field '{name}'")
        kwargs: dict[str, Any] = {}
        for name in _STR_FIELDS + _JSON_FIELDS:
            if name not in md:
                continue
            if name in _STR_FIELDS:
                kwargs[name] = md[name]
            else:
                try:
                    kwargs[name] = json.loads(md[name])
                except json.JSONDecodeError:
                    raise ArtifactError(f"{where}: field '{name}' is not valid JSON") from None
        extra = {k: v for k, v in md.items() if k not in _ALL_FIELDS}
        meta = cls(**kwargs, extra=extra)
        validate_meta(meta, where)
        return meta


_STR_FIELDS = ("format", "kind", "agent", "env_id", "trained_on", "training_command", "checksum", "created",
               "description")
_JSON_FIELDS = ("version", "seed", "steps", "episodes", "wall_clock_s", "interface", "config", "evaluation",
                "software")
_ALL_FIELDS = set(_STR_FIELDS + _JSON_FIELDS)
_OPTIONAL = ("created", "description")
_FILLED_BY_SAVE = ("format", "checksum", "created")
_DEFAULTED = ("evaluation", "software", "description")
_REQUIRED = tuple(n for n in _STR_FIELDS + _JSON_FIELDS if n not in _OPTIONAL)

#: Metadata fields a file must carry (for documentation and tests).
REQUIRED_FIELDS = _REQUIRED


def check_format(fmt: str, where: str) -> tuple[int, int]:
    """Parse "hide-artifact/M.m"; refuse an unknown major version, warn on a newer minor."""
    m = _FORMAT_RE.match(fmt)
    if not m:
        raise ArtifactError(f"{where}: unknown format {fmt!r} (this hide reads {FORMAT_NAME}/{FORMAT_MAJOR}.x)")
    major, minor = int(m.group(1)), int(m.group(2))
    if major != FORMAT_MAJOR:
        newer = "newer than" if major > FORMAT_MAJOR else "unknown to"
        raise ArtifactError(f"{where}: format {fmt} is {newer} this hide (it reads {FORMAT_NAME}/{FORMAT_MAJOR}.x)"
                            + ("; upgrade hide" if major > FORMAT_MAJOR else ""))
    if minor > FORMAT_MINOR:
        warnings.warn(f"{where}: format {fmt} is newer than this hide's {FORMAT}; fields it does not know are ignored",
                      ArtifactFormatWarning, stacklevel=3)
    return major, minor


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def validate_meta(meta: ArtifactMeta, where: str) -> None:
    """Check every field's type and range; raise ArtifactError naming the first bad field."""

    def bad(name: str, why: str) -> ArtifactError:
        return ArtifactError(f"{where}: field '{name}' {why} (got {getattr(meta, name)!r})")

    if meta.kind not in KINDS:
        raise bad("kind", "must be planner or controller")
    if not isinstance(meta.agent, str) or not _AGENT_RE.match(meta.agent):
        raise bad("agent", "must be a lowercase name such as ant, ball, arm, reacher")
    if not _is_int(meta.version) or meta.version < 1:
        raise bad("version", "must be an integer >= 1")
    for name in ("seed", "steps", "episodes"):
        if not _is_int(getattr(meta, name)) or getattr(meta, name) < 0:
            raise bad(name, "must be an integer >= 0")
    if isinstance(meta.wall_clock_s, bool) or not isinstance(meta.wall_clock_s, (int, float)) or meta.wall_clock_s < 0:
        raise bad("wall_clock_s", "must be a number >= 0")
    for name in ("env_id", "trained_on", "training_command"):
        if not isinstance(getattr(meta, name), str) or not getattr(meta, name):
            raise bad(name, "must be a non-empty string")
    if not re.search(r"-v\d+$", meta.env_id):
        raise bad("env_id", "must be a versioned id such as hide/AntMaze-v0")
    if not isinstance(meta.config, dict):
        raise bad("config", "must be an object")
    if not isinstance(meta.software, dict) or not all(isinstance(v, str) for v in meta.software.values()):
        raise bad("software", "must map package names to version strings")
    if not isinstance(meta.evaluation, dict):
        raise bad("evaluation", "must map layout names to results")
    for layout, res in meta.evaluation.items():
        if not isinstance(res, dict) or "success_rate" not in res:
            raise ArtifactError(f"{where}: field 'evaluation.{layout}' must be an object with a success_rate")
        r = res["success_rate"]
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not 0.0 <= r <= 1.0:
            raise ArtifactError(f"{where}: field 'evaluation.{layout}.success_rate' must be in [0, 1] (got {r!r})")
        if "episodes" in res and (not _is_int(res["episodes"]) or res["episodes"] < 0):
            raise ArtifactError(f"{where}: field 'evaluation.{layout}.episodes' must be an integer >= 0")
    interface_from_dict(meta.kind, meta.interface, where=f"{where}: interface")
    if meta.checksum and not _CHECKSUM_RE.match(meta.checksum):
        raise bad("checksum", "must be sha256:<64 hex digits>")


# -- the safetensors container, read without torch ----------------------------------------------


@dataclass
class _Parsed:
    header: dict[str, Any]
    data: memoryview  # the tensor byte buffer (after the header)

    @property
    def metadata(self) -> dict[str, str] | None:
        return self.header.get("__metadata__")

    def entries(self) -> Iterable[tuple[str, str, list[int], memoryview]]:
        for name in sorted(k for k in self.header if k != "__metadata__"):
            info = self.header[name]
            b, e = info["data_offsets"]
            yield name, info["dtype"], info["shape"], self.data[b:e]


def _parse(data: bytes, where: str, header_only: bool = False) -> _Parsed:
    """Parse a safetensors file's bytes; refuse anything else with a message saying what it is."""
    if len(data) == 0:
        raise ArtifactError(f"{where}: empty file, not a safetensors file")
    n = int.from_bytes(data[:8], "little") if len(data) >= 8 else 0
    if len(data) < 9 or data[8:9] != b"{" or n < 2 or n > _MAX_HEADER:
        # not a safetensors header: say what it is instead, when that is recognisable
        if data[:4] == b"PK\x03\x04":
            raise ArtifactError(f"{where}: not a safetensors file (a zip archive, as torch.save writes; "
                                "hide never unpickles)")
        if data[:1] == b"\x80" and data[1:2] in (b"\x02", b"\x03", b"\x04", b"\x05"):
            raise ArtifactError(f"{where}: not a safetensors file (a Python pickle; hide never unpickles)")
        if len(data) < 9:
            raise ArtifactError(f"{where}: truncated ({len(data)} bytes), or not a safetensors file")
        raise ArtifactError(f"{where}: not a safetensors file (no safetensors header)")
    if 8 + n > len(data):
        raise ArtifactError(f"{where}: truncated: the header needs {8 + n} bytes, the file has {len(data)}")
    try:
        header = json.loads(bytes(data[8:8 + n]))
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise ArtifactError(f"{where}: not a safetensors file (its header is not JSON)") from None
    if not isinstance(header, dict):
        raise ArtifactError(f"{where}: not a safetensors file (its header is not an object)")
    md = header.get("__metadata__")
    if md is not None and not (isinstance(md, dict) and all(isinstance(v, str) for v in md.values())):
        raise ArtifactError(f"{where}: corrupt safetensors header (__metadata__ must map strings to strings)")
    buf = memoryview(data)[8 + n:]
    end = 0
    for name, info in header.items():
        if name == "__metadata__":
            continue
        try:
            dtype, shape, (b, e) = info["dtype"], info["shape"], info["data_offsets"]
        except (TypeError, KeyError, ValueError):
            raise ArtifactError(f"{where}: corrupt safetensors header (tensor '{name}')") from None
        if dtype not in DTYPE_SIZES:
            raise ArtifactError(f"{where}: tensor '{name}' has an unknown dtype {dtype!r}")
        if not (isinstance(shape, list) and all(_is_int(s) and s >= 0 for s in shape)):
            raise ArtifactError(f"{where}: corrupt safetensors header (tensor '{name}' shape {shape!r})")
        count = 1
        for s in shape:
            count *= s
        if not (_is_int(b) and _is_int(e) and 0 <= b <= e) or e - b != count * DTYPE_SIZES[dtype]:
            raise ArtifactError(f"{where}: corrupt safetensors header (tensor '{name}' offsets {[b, e]!r})")
        end = max(end, e)
    if not header_only and end > len(buf):
        raise ArtifactError(f"{where}: truncated: the tensors need {8 + n + end} bytes, the file has {len(data)}")
    return _Parsed(header=header, data=buf)


def _checksum_entries(entries: Iterable[tuple[str, str, Sequence[int], Any]]) -> str:
    h = hashlib.sha256(b"hide-tensors/1\n")
    for name, dtype, shape, raw in sorted(entries, key=lambda e: e[0]):
        line = json.dumps({"dtype": dtype, "name": name, "shape": list(shape)}, sort_keys=True,
                          separators=(",", ":"), ensure_ascii=True) + "\n"
        h.update(line.encode("ascii"))
        h.update(raw)
    return "sha256:" + h.hexdigest()


_TORCH_DTYPES = {"bool": "BOOL", "uint8": "U8", "int8": "I8", "int16": "I16", "uint16": "U16", "float16": "F16",
                 "bfloat16": "BF16", "int32": "I32", "uint32": "U32", "float32": "F32", "int64": "I64",
                 "uint64": "U64", "float64": "F64", "float8_e5m2": "F8_E5M2", "float8_e4m3fn": "F8_E4M3"}


def tensor_checksum(tensors: Mapping[str, "torch.Tensor"]) -> str:
    """The canonical checksum of a dict of tensors (as `save_artifact` would record it)."""
    import torch

    def raw(t: torch.Tensor) -> bytes:
        t = t.detach().cpu().contiguous().reshape(-1)
        return t.view(torch.uint8).numpy().tobytes() if t.numel() else b""

    return _checksum_entries((k, _TORCH_DTYPES[str(v.dtype).removeprefix("torch.")], list(v.shape), raw(v))
                             for k, v in tensors.items())


# -- the Artifact ---------------------------------------------------------------------------------

ShapeSpec = Mapping[str, Sequence["int | None"]]
_EXPECTED_SHAPES: dict[str, Callable[[ArtifactMeta], ShapeSpec]] = {}


def register_expected_shapes(kind: str, fn: Callable[[ArtifactMeta], ShapeSpec]) -> None:
    """Let a layer's owner declare which tensors (name -> shape, None = any size) a `kind` layer must have,
    computed from its metadata (e.g. the interface's obs and action sizes). `load_artifact` applies it."""
    if kind not in KINDS:
        raise ValueError(f"unknown layer kind {kind!r}")
    _EXPECTED_SHAPES[kind] = fn


@dataclass
class Artifact:
    """A loaded, verified layer: its metadata and its tensors."""

    meta: ArtifactMeta
    tensors: dict[str, "torch.Tensor"]
    path: Path
    """The local file it was read from (for hub references: the file in the Hugging Face cache)."""
    file_sha256: str
    """sha256 of the whole file (what the hub's LFS ETag is)."""
    source: "Resolved | None" = None
    """How it was found (zoo name, path or hub location with commit), when loaded from a reference."""

    @property
    def checksum(self) -> str:
        return self.meta.checksum

    @property
    def display(self) -> str:
        return self.source.display if self.source is not None else str(self.path)

    def check_shapes(self, expected: ShapeSpec, *, strict: bool = True) -> None:
        """Refuse tensors that do not have the expected shapes (None matches any size). With `strict`,
        tensors the spec does not name are refused too."""
        problems: list[str] = []
        for name, shape in expected.items():
            if name not in self.tensors:
                problems.append(f"tensor '{name}' is missing")
                continue
            got = tuple(self.tensors[name].shape)
            want = tuple(shape)
            if len(got) != len(want) or any(w is not None and w != g for w, g in zip(want, got)):
                want_s = "(" + ", ".join("*" if w is None else str(w) for w in want) + ")"
                problems.append(f"tensor '{name}' has shape {got}, the {self.meta.kind} needs {want_s}")
        if strict:
            problems += [f"unexpected tensor '{n}'" for n in sorted(set(self.tensors) - set(expected))]
        if problems:
            more = f" (and {len(problems) - 3} more)" if len(problems) > 3 else ""
            raise ArtifactError(f"{self.display}: " + "; ".join(problems[:3]) + more)

    def state_dict(self, prefix: str = "") -> dict[str, "torch.Tensor"]:
        """The tensors whose names start with `prefix` ("actor."), with the prefix removed."""
        return {k[len(prefix):]: v for k, v in self.tensors.items() if k.startswith(prefix)}


def save_artifact(path: str | Path, tensors: Mapping[str, "torch.Tensor"],
                  meta: ArtifactMeta | Mapping[str, Any]) -> Path:
    """Write a layer as a hide artifact, atomically. Fills `format`, `created` and `checksum`; validates
    every field first. Returns the path. Parent folders are created."""
    import safetensors.torch
    import torch

    path = Path(path)
    meta = dataclasses.replace(meta) if isinstance(meta, ArtifactMeta) else ArtifactMeta.from_dict(meta)
    if meta.format != FORMAT:
        raise ArtifactError(f"{path}: cannot write format {meta.format!r}; this hide writes {FORMAT}")
    if not meta.created:
        meta.created = _now()
    meta.checksum = ""
    validate_meta(meta, str(path))
    clean: dict[str, torch.Tensor] = {}
    for name, t in tensors.items():
        if not isinstance(name, str) or not name or name == "__metadata__":
            raise ArtifactError(f"{path}: invalid tensor name {name!r}")
        if not isinstance(t, torch.Tensor):
            raise ArtifactError(f"{path}: tensor '{name}' is a {type(t).__name__}, not a torch.Tensor")
        clean[name] = t.detach().cpu().contiguous().clone()
    if not clean:
        raise ArtifactError(f"{path}: an artifact needs at least one tensor")
    first = safetensors.torch.save(clean, metadata=meta.to_metadata())
    meta.checksum = _checksum_entries(_parse(first, str(path)).entries())
    data = safetensors.torch.save(clean, metadata=meta.to_metadata())
    if _checksum_entries(_parse(data, str(path)).entries()) != meta.checksum:  # pragma: no cover - a bug guard
        raise RuntimeError("hide: artifact checksum changed between serialisations")
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, data)
    return path


def _read_bytes(path: Path, where: str) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise ArtifactError(f"{where}: no such file") from None
    except IsADirectoryError:
        raise ArtifactError(f"{where}: is a folder, not an artifact file") from None
    except OSError as e:
        raise ArtifactError(f"{where}: cannot read ({e.strerror})") from None


def read_meta(path: str | Path, *, where: str | None = None) -> ArtifactMeta:
    """Read and validate only the metadata (header) of an artifact: fast, no torch, no checksum."""
    path = Path(path)
    where = where or str(path)
    try:
        with open(path, "rb") as f:
            head = f.read(8)
            n = int.from_bytes(head, "little") if len(head) == 8 else 0
            data = head + f.read(min(n, _MAX_HEADER)) if n <= _MAX_HEADER else head + f.read(16)
    except FileNotFoundError:
        raise ArtifactError(f"{where}: no such file") from None
    except IsADirectoryError:
        raise ArtifactError(f"{where}: is a folder, not an artifact file") from None
    parsed = _parse(data, where, header_only=True)
    return _meta_of(parsed, where)


def _meta_of(parsed: _Parsed, where: str) -> ArtifactMeta:
    md = parsed.metadata
    if md is None:
        raise ArtifactError(f"{where}: has no hide metadata (a safetensors file, but not a hide artifact)")
    return ArtifactMeta.from_metadata(md, where)


def verify_file(path: str | Path, *, where: str | None = None) -> tuple[ArtifactMeta, str]:
    """Fully check an artifact file without making tensors: container, metadata, checksum.
    Returns (meta, sha256 of the file)."""
    path = Path(path)
    where = where or str(path)
    data = _read_bytes(path, where)
    _parsed, meta = _parse_verified(data, where)
    return meta, hashlib.sha256(data).hexdigest()


def _parse_verified(data: bytes, where: str) -> "tuple[_Parsed, ArtifactMeta]":
    """Parse an artifact's bytes and check its tensors against the checksum in its metadata."""
    parsed = _parse(data, where)
    meta = _meta_of(parsed, where)
    got = _checksum_entries(parsed.entries())
    if got != meta.checksum:
        raise ArtifactError(f"{where}: checksum mismatch: the metadata says {meta.checksum[:19]}..., the tensors "
                            f"hash to {got[:19]}... (the file was corrupted or edited)")
    return parsed, meta


def load_artifact(ref: "str | Path | Resolved", *, kind: str | None = None,
                  expected_shapes: ShapeSpec | Callable[[ArtifactMeta], ShapeSpec] | None = None,
                  zoo_dir: str | Path | None = None) -> Artifact:
    """Load and verify a layer from a zoo name (`ant`, `ant/planner@v2`), a path, or `hf://OWNER/REPO...`.

    `kind` ("planner"/"controller") picks the layer of a bare agent name and is checked against the file.
    Tensor shapes are checked with `expected_shapes` (a spec or a function of the metadata), else with
    what the layer's owner registered (`register_expected_shapes`). Raises ArtifactError.
    """
    import safetensors.torch

    from hidecli.zoo.refs import Resolved, resolve

    if isinstance(ref, Resolved):
        src = ref
    elif isinstance(ref, Path):
        src = resolve(str(ref), kind=kind, zoo_dir=zoo_dir, force_path=True)
    else:
        src = resolve(ref, kind=kind, zoo_dir=zoo_dir)
    where = src.display
    data = _read_bytes(src.path, where)
    parsed, meta = _parse_verified(data, where)
    if kind is not None and meta.kind != kind:
        raise ArtifactError(f"{where}: is a {meta.kind} ({meta.agent}), a {kind} was asked for")
    try:
        tensors = safetensors.torch.load(data)
    except Exception as e:  # safetensors raises its own error type
        raise ArtifactError(f"{where}: unreadable safetensors data ({str(e).splitlines()[0]})") from None
    art = Artifact(meta=meta, tensors=tensors, path=src.path, file_sha256=hashlib.sha256(data).hexdigest(), source=src)
    spec = expected_shapes if expected_shapes is not None else _EXPECTED_SHAPES.get(meta.kind)
    if spec is not None:
        art.check_shapes(spec(meta) if callable(spec) else spec)
    return art
