"""The messages on the Zenoh bus: versioned, validated, msgpack (JSON from outside).

Every message is a frozen dataclass that validates itself on construction, so
a message built here and a message decoded from the wire obey the same rules.
On the wire a message is a map ``{"v": 1, "type": <TYPE>, ...fields}``.
Unknown fields are ignored (the contract only ever adds optional fields).
Numpy arrays travel as raw bytes with their dtype and shape.

`decode` never raises anything but `ProtocolError`: a peer that sends garbage
gets its message dropped with a reason, never a crash. No pickle anywhere.
Task submissions (and shutdown) come from outside the project and may also be
JSON (encoding ``application/json``, or no encoding and bytes that open with
``{``: `wire_format`); a submission's ``v`` and ``type`` fields are then
optional (a shutdown's never are).

Messages between the coordinator and its robots carry the mission run's
``instance`` id (random, new for every run, kept across a ``--resume``): an
agent of one run never acts on another run's messages, and the coordinator
never takes another run's robots for its own.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from numbers import Integral, Real
from typing import TYPE_CHECKING, Any, ClassVar, Mapping, Self

import msgpack
import numpy as np

from .coords import Coord
from .keys import KeyNameError, check_chunk

if TYPE_CHECKING:
    from .cost_delta import CostDelta
    from .cost_source import CostRequest

# The same letters as maps.TERRAIN and maps.KNOWN; not imported from there so that a submitter does not load scipy.
TERRAIN = frozenset("SW")
MAP_LETTERS = frozenset(".G@OTSW")

PROTOCOL_VERSION = 1
MSGPACK = "application/msgpack"
JSON = "application/json"

# Size limits: every message is bounded, so one bad peer cannot make another allocate without limit.
MAX_PAYLOAD_BYTES = 16 * 1024 * 1024
MAX_TASKS = 1024                      # tasks in one cost request
MAX_MATRIX_SIDE = MAX_TASKS + 1       # a cost matrix is (M+1)x(M+1)
MAX_ROBOTS = 1024                     # route starts in one cost request
MAX_CELLS = 65536                     # cells in one plan or occupied broadcast
MAX_ERRANDS = 64                      # errands of one task (tsotan_dist.coords.MAX_ERRANDS)
MAX_COORD = 65535                     # a map side
MAX_TIME = 2**40                      # timesteps and rounds
MAX_TEXT = 256                        # reasons
MAX_SPEED = 64
MAX_RADIUS = 1000.0
MAX_COUNT = 2**31
# Cost arrays travel as little-endian floats, or (cost reply layout 2) as unsigned integers whose
# dtype's largest value stands for inf; task indices of a delta as signed integers.
MATRIX_DTYPES = ("<f8", "<f4", "<u1", "<u2", "<u4")
UNSIGNED_DTYPES = ("<u1", "<u2", "<u4")
INDEX_DTYPES = ("<i2", "<i4")
_ITEM_BYTES = {dtype: np.dtype(dtype).itemsize for dtype in MATRIX_DTYPES + INDEX_DTYPES}
_INF_MARKS = {dtype: np.iinfo(dtype).max for dtype in UNSIGNED_DTYPES}   # np.iinfo is slow to ask per array
# Cost reply layouts: 1, a whole float matrix; 2, also integer arrays and deltas against a held
# matrix (tsotan_dist/cost_delta.py). A coordinator names the newest it reads in its request.
COST_REPLY_VERSION = 2

TASK_EVENTS = ("accepted", "assigned", "errand", "completed", "reopened", "rejected", "cancelled")
REPLY_STATUSES = ("accepted", "rejected")
CANCEL_STATUSES = ("cancelled", "done", "unknown")   # a cancellation's outcome (TaskCancelReply)


class ProtocolError(ValueError):
    """A message that cannot be encoded or decoded; ``reason`` says why."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


# -- field checks (all raise ProtocolError) ----------------------------------------------
def _int(value: Any, name: str, low: int = 0, high: int = MAX_TIME) -> int:
    if type(value) is int and low <= value <= high:   # the common case, without the slow ABC check
        return value
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise ProtocolError(f"{name} must be an integer, got {type(value).__name__}")
    value = int(value)
    if not low <= value <= high:
        raise ProtocolError(f"{name} must be in [{low}, {high}], got {value}")
    return value


def _float(value: Any, name: str, low: float = 0.0, high: float = math.inf, allow_inf: bool = False) -> float:
    if type(value) in (int, float) and low <= value <= high and (value < math.inf or allow_inf):
        return float(value)   # the common case (NaN fails the range test and takes the long way)
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ProtocolError(f"{name} must be a number, got {type(value).__name__}")
    value = float(value)
    if math.isnan(value):
        raise ProtocolError(f"{name} must not be NaN")
    if math.isinf(value) and not (allow_inf and value > 0):
        raise ProtocolError(f"{name} must be finite, got {value}")
    if not low <= value <= high:
        raise ProtocolError(f"{name} must be in [{low}, {high}], got {value}")
    return value


def _bool(value: Any, name: str) -> bool:
    if not isinstance(value, bool):
        raise ProtocolError(f"{name} must be true or false, got {type(value).__name__}")
    return value


def _text(value: Any, name: str, max_length: int = MAX_TEXT) -> str:
    if not isinstance(value, str):
        raise ProtocolError(f"{name} must be a string, got {type(value).__name__}")
    if len(value) > max_length:
        raise ProtocolError(f"{name} is longer than {max_length} characters")
    return value


def _chunk(value: Any, name: str) -> str:
    try:
        return check_chunk(value, name)
    except KeyNameError as error:
        raise ProtocolError(str(error)) from None


def _choice(value: Any, name: str, choices: tuple[str, ...]) -> str:
    if value not in choices or not isinstance(value, str):
        raise ProtocolError(f"{name} must be one of {', '.join(choices)}, got {value!r}")
    return value


def _cell(value: Any, name: str) -> Coord:
    if type(value) in (list, tuple) and len(value) == 2:
        x, y = value
        if type(x) is int and type(y) is int and 0 <= x <= MAX_COORD and 0 <= y <= MAX_COORD:
            return (x, y)
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ProtocolError(f"{name} must be a cell [x, y], got {type(value).__name__}")
    return (_int(value[0], f"{name}.x", 0, MAX_COORD), _int(value[1], f"{name}.y", 0, MAX_COORD))


def _cells(value: Any, name: str, max_count: int = MAX_CELLS) -> tuple[Coord, ...]:
    if not isinstance(value, (list, tuple)):
        raise ProtocolError(f"{name} must be a list of cells, got {type(value).__name__}")
    if len(value) > max_count:
        raise ProtocolError(f"{name} has {len(value)} cells, more than {max_count}")
    cells = []
    for c in value:   # `_cell`'s first test inline: agents read hundreds of cells per cost request
        if type(c) in (list, tuple) and len(c) == 2:
            x, y = c
            if type(x) is int and type(y) is int and 0 <= x <= MAX_COORD and 0 <= y <= MAX_COORD:
                cells.append((x, y))
                continue
        cells.append(_cell(c, f"{name}[{len(cells)}]"))
    return tuple(cells)


def _errands(value: Any, name: str) -> tuple[Coord, ...]:
    """A task's errands: 1 to MAX_ERRANDS cells."""
    cells = _cells(value, name, MAX_ERRANDS)
    if not cells:
        raise ProtocolError(f"{name} must hold at least one cell")
    return cells


def _tails(value: Any, tasks: int) -> tuple[tuple[Coord, ...], ...]:
    """A cost request's ``tails``: for each task, its errands after the first (absent: all one-errand)."""
    if value is None:
        return ()
    if not isinstance(value, (list, tuple)) or len(value) != tasks:
        raise ProtocolError(f"tails must be a list of one cell list per task ({tasks})")
    tails = tuple(_cells(tail, f"tails[{k}]", MAX_ERRANDS - 1) for k, tail in enumerate(value))
    return tails if any(tails) else ()


def _matrix(value: Any, name: str) -> np.ndarray:
    """A square float matrix of travel times (side 1..MAX_MATRIX_SIDE), read-only: entries finite and
    >= 0, or +inf (unreachable). A delta's rows and columns are checked by `CostDelta`."""
    if not isinstance(value, np.ndarray):
        raise ProtocolError(f"{name} must be a numpy array, got {type(value).__name__}")
    if value.ndim != 2 or value.shape[0] != value.shape[1]:
        raise ProtocolError(f"{name} must be a square matrix, got shape {value.shape}")
    if not 1 <= value.shape[0] <= MAX_MATRIX_SIDE:
        raise ProtocolError(f"{name} side must be in [1, {MAX_MATRIX_SIDE}], got {value.shape[0]}")
    if value.dtype.kind not in "fiu":
        raise ProtocolError(f"{name} must hold numbers, got dtype {value.dtype}")
    matrix = np.array(value, dtype=np.float64)
    if not (matrix >= 0).all():   # one pass for both (NaN fails the comparison), then say which
        raise ProtocolError(f"{name} has NaN entries" if np.isnan(matrix).any() else f"{name} has negative entries")
    matrix.setflags(write=False)
    return matrix


def _as_unsigned(values: np.ndarray) -> tuple[str, np.ndarray] | None:
    """``(dtype, values)`` in the smallest unsigned dtype whose largest value (inf) exceeds every
    finite entry, when every finite entry is a whole number; else None."""
    finite = np.isfinite(values)
    entries = values[finite]
    if not np.array_equal(entries, np.floor(entries)):
        return None
    top = float(entries.max(initial=0.0))
    for dtype in UNSIGNED_DTYPES:
        mark = np.iinfo(dtype).max
        if top < mark:
            return dtype, np.where(finite, values, mark).astype(dtype)
    return None


def _array_to_wire(values: np.ndarray, compact: bool = False) -> dict[str, Any]:
    """``{"dtype", "shape", "data"}``: little-endian float64, or with ``compact`` unsigned integers when
    the entries allow (`_as_unsigned`)."""
    dtype, packed = (_as_unsigned(values) if compact else None) or ("<f8", np.ascontiguousarray(values, "<f8"))
    return {"dtype": dtype, "shape": list(packed.shape), "data": packed.tobytes()}


def _array_to_wire_index(indices: np.ndarray) -> dict[str, Any]:
    """A delta's task indices (-1 and 1..MAX_TASKS) as little-endian int16."""
    little = np.ascontiguousarray(indices, dtype="<i2")
    return {"dtype": "<i2", "shape": list(little.shape), "data": little.tobytes()}


def _array_from_wire(value: Any, name: str, dtypes: tuple[str, ...] = MATRIX_DTYPES, ndim: int = 2,
                     least: int = 1) -> np.ndarray:
    """A raw array ``{"dtype", "shape", "data"}``; each side in [least, MAX_MATRIX_SIDE]. Unsigned
    cost arrays come back as floats with inf where their dtype's largest value stood."""
    if not isinstance(value, dict):
        raise ProtocolError(f"{name} must be a map with dtype, shape and data")
    dtype = _choice(value.get("dtype"), f"{name}.dtype", dtypes)
    shape = value.get("shape")
    if not isinstance(shape, (list, tuple)) or len(shape) != ndim:
        raise ProtocolError(f"{name}.shape must be {ndim} sizes" if ndim != 2 else f"{name}.shape must be [rows, columns]")
    sides = tuple(_int(s, f"{name}.shape", least, MAX_MATRIX_SIDE) for s in shape)
    data = value.get("data")
    if not isinstance(data, (bytes, bytearray)):
        raise ProtocolError(f"{name}.data must be raw bytes, got {type(data).__name__}")
    expected = math.prod(sides) * _ITEM_BYTES[dtype]
    if len(data) != expected:
        shown = "x".join(map(str, sides))
        raise ProtocolError(f"{name}.data has {len(data)} bytes, shape {shown} {dtype} needs {expected}")
    array = np.frombuffer(bytes(data), dtype=dtype).reshape(sides)
    if dtype in UNSIGNED_DTYPES:
        floats = array.astype(np.float64)
        floats[array == _INF_MARKS[dtype]] = np.inf
        return floats
    return array


def _instance(value: Any) -> str | None:
    """A mission run's instance id (a key chunk), or None for a message that names none."""
    return None if value is None else _chunk(value, "instance")


def _with_instance(fields: dict[str, Any], instance: str | None) -> dict[str, Any]:
    if instance is not None:
        fields["instance"] = instance
    return fields


def _set(message: object, name: str, value: Any) -> None:
    object.__setattr__(message, name, value)


# -- wire format ---------------------------------------------------------------------------
def _is_json(encoding: object) -> bool:
    text = str(encoding or "")
    return text.startswith(JSON) or text.startswith("text/json")


# Encodings that say nothing about the bytes: what a plain `session.get(key, payload=...)` sends
# (zenoh/bytes), or a generic text label.
_UNLABELLED = frozenset({"", "zenoh/bytes", "zenoh/string", "text/plain", "application/octet-stream"})


def wire_format(data: Any, encoding: object = None) -> str:
    """`JSON` or `MSGPACK`: what a payload from outside is written in.

    The encoding header decides when it names a format; an unlabelled payload
    is JSON when it opens with ``{`` (after blanks). That cannot misread a
    msgpack message: a msgpack map opens with a byte in 0x80-0x8f or
    0xde-0xdf, and ``{`` or a blank would be a bare msgpack integer.
    """
    if _is_json(encoding):
        return JSON
    if str(encoding or "").split(";")[0] not in _UNLABELLED:
        return MSGPACK
    if isinstance(data, memoryview):
        data = data.tobytes()
    opening = bytes(data[:64]).lstrip() if isinstance(data, (bytes, bytearray)) else b""
    return JSON if opening.startswith(b"{") else MSGPACK


def _reject_ext(code: int, data: bytes) -> None:
    raise ProtocolError(f"msgpack extension type {code} is not allowed")


def _load(data: Any, encoding: object, allow_json: bool) -> dict[str, Any]:
    if isinstance(data, memoryview):
        data = data.tobytes()
    if not isinstance(data, (bytes, bytearray)):
        raise ProtocolError(f"a payload must be bytes, got {type(data).__name__}")
    if len(data) > MAX_PAYLOAD_BYTES:
        raise ProtocolError(f"payload of {len(data)} bytes is larger than {MAX_PAYLOAD_BYTES}")
    if not data:
        raise ProtocolError("empty payload")
    if _is_json(encoding) or (allow_json and wire_format(data, encoding) == JSON):
        if not allow_json:
            raise ProtocolError("JSON is only accepted for messages from outside the project")
        try:
            body = json.loads(bytes(data).decode("utf-8"))
        except Exception as error:   # noqa: BLE001 - any decoding failure is a protocol error
            raise ProtocolError(f"malformed JSON: {error}") from None
    else:
        try:
            body = msgpack.unpackb(bytes(data), raw=False, strict_map_key=True, ext_hook=_reject_ext)
        except ProtocolError:
            raise
        except Exception as error:   # noqa: BLE001
            raise ProtocolError(f"malformed msgpack: {type(error).__name__}: {error}") from None
    if not isinstance(body, dict):
        raise ProtocolError(f"a message must be a map, got {type(body).__name__}")
    return body


class _Body:
    """Field access on a decoded map that reports a missing field as a ProtocolError."""

    def __init__(self, body: dict[str, Any], type_name: str) -> None:
        self.body = body
        self.type_name = type_name

    def required(self, name: str) -> Any:
        if name not in self.body:
            raise ProtocolError(f"{self.type_name}: missing field {name!r}")
        return self.body[name]

    def optional(self, name: str, default: Any = None) -> Any:
        value = self.body.get(name, default)
        return default if value is None else value


class Message:
    """Base of every message: `encode` to bytes, `decode` from bytes."""

    TYPE: ClassVar[str]
    ACCEPTS_JSON: ClassVar[bool] = False
    LENIENT: ClassVar[bool] = False      # outside tools may leave out "v" and "type"

    def _fields(self) -> dict[str, Any]:
        raise NotImplementedError

    @classmethod
    def _from_body(cls, body: _Body) -> Self:
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        return {"v": PROTOCOL_VERSION, "type": self.TYPE, **self._fields()}

    def encode(self, encoding: str = MSGPACK) -> bytes:
        if _is_json(encoding):
            data = json.dumps(self.to_dict(), separators=(",", ":")).encode()
        else:
            data = msgpack.packb(self.to_dict(), use_bin_type=True)
        if len(data) > MAX_PAYLOAD_BYTES:
            raise ProtocolError(f"{self.TYPE}: encoded size {len(data)} is larger than {MAX_PAYLOAD_BYTES}")
        return data

    @classmethod
    def decode(cls, data: Any, encoding: object = None) -> Self:
        return cls._decode(data, encoding)

    @classmethod
    def _decode(cls, data: Any, encoding: object, **options: Any) -> Self:
        body = _load(data, encoding, cls.ACCEPTS_JSON)
        lenient = cls.LENIENT
        version = body.get("v", PROTOCOL_VERSION if lenient else None)
        if isinstance(version, bool) or version != PROTOCOL_VERSION:
            raise ProtocolError(f"unsupported protocol version {version!r} (expected {PROTOCOL_VERSION})")
        kind = body.get("type", cls.TYPE if lenient else None)
        if kind != cls.TYPE:
            raise ProtocolError(f"expected a {cls.TYPE!r} message, got type {kind!r}")
        try:
            return cls._from_body(_Body(body, cls.TYPE), **options)
        except ProtocolError as error:
            raise ProtocolError(f"{cls.TYPE}: {error.reason}") from None
        except Exception as error:   # noqa: BLE001 - a validation gap must still surface as a ProtocolError
            raise ProtocolError(f"{cls.TYPE}: invalid message: {type(error).__name__}: {error}") from None


# -- robots ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class RobotHello(Message):
    """A robot introduces itself: its spec (`RobotSpec`) and the cell it stands on now."""

    TYPE: ClassVar[str] = "hello"

    robot_id: str
    start: Coord
    cell: Coord
    radius: float = 0.3
    speed: int = 1
    connectivity: int = 4
    terrain: frozenset[str] = frozenset()
    instance: str | None = None     # the mission run the agent belongs to (None: it has not learnt it yet)

    def __post_init__(self) -> None:
        _set(self, "robot_id", _chunk(self.robot_id, "robot_id"))
        _set(self, "instance", _instance(self.instance))
        _set(self, "start", _cell(self.start, "start"))
        _set(self, "cell", _cell(self.cell, "cell"))
        _set(self, "radius", _float(self.radius, "radius", 0.0, MAX_RADIUS))
        if self.radius <= 0:
            raise ProtocolError("radius must be positive")
        _set(self, "speed", _int(self.speed, "speed", 1, MAX_SPEED))
        _set(self, "connectivity", _int(self.connectivity, "connectivity", 4, 8))
        if self.connectivity not in (4, 8):
            raise ProtocolError(f"connectivity must be 4 or 8, got {self.connectivity!r}")
        terrain = self.terrain
        if isinstance(terrain, str):
            terrain = frozenset(terrain)
        if not isinstance(terrain, (frozenset, set, list, tuple)) or not all(
                isinstance(t, str) and t in TERRAIN for t in terrain):
            raise ProtocolError(f"terrain may only hold {sorted(TERRAIN)}, got {self.terrain!r}")
        _set(self, "terrain", frozenset(terrain))

    @classmethod
    def from_spec(cls, spec, cell: Coord | None = None, instance: str | None = None) -> RobotHello:
        return cls(spec.id, spec.start, spec.start if cell is None else cell, spec.radius, spec.speed,
                   spec.connectivity, spec.terrain, instance)

    def spec(self):
        from .graphs import RobotSpec   # graphs pulls in scipy/networkx; submitters never need it
        return RobotSpec(self.robot_id, self.start, self.radius, self.speed, self.connectivity, self.terrain)

    def _fields(self) -> dict[str, Any]:
        return _with_instance({"id": self.robot_id, "start": list(self.start), "cell": list(self.cell),
                               "radius": self.radius, "speed": self.speed, "connectivity": self.connectivity,
                               "terrain": "".join(sorted(self.terrain))}, self.instance)

    @classmethod
    def _from_body(cls, body: _Body) -> RobotHello:
        terrain = body.optional("terrain", "")
        if not isinstance(terrain, str):
            raise ProtocolError("terrain must be a string of terrain letters")
        return cls(body.required("id"), body.required("start"), body.required("cell"), body.optional("radius", 0.3),
                   body.optional("speed", 1), body.optional("connectivity", 4), frozenset(terrain),
                   body.optional("instance"))


@dataclass(frozen=True)
class CostQuery(Message):
    """A `CostRequest` on the wire: the payload of a get on ``agents/*/cost``.

    ``reply_version`` is the newest cost reply layout the coordinator reads (1:
    a whole float matrix; 2: also unsigned integer arrays and deltas);
    ``bases[robot]`` the round of that robot's matrix it holds, which the robot
    may answer a delta against (layout 2 only)."""

    TYPE: ClassVar[str] = "cost_request"

    request: CostRequest
    instance: str | None = None
    bases: Mapping[str, int] = field(default_factory=dict)
    reply_version: int = 1

    def __post_init__(self) -> None:
        from .cost_source import CostRequest   # cost generation pulls in scipy: only the cost path pays
        _set(self, "instance", _instance(self.instance))
        request = self.request
        if not isinstance(request, CostRequest):
            raise ProtocolError(f"request must be a CostRequest, got {type(request).__name__}")
        _int(request.round, "round")
        _cells(request.tasks, "tasks", MAX_TASKS)
        _cells(request.occupied, "occupied")
        if request.tails:
            _tails(request.tails, len(request.tasks))
        if len(request.starts) > MAX_ROBOTS:
            raise ProtocolError(f"starts has {len(request.starts)} robots, more than {MAX_ROBOTS}")
        for robot_id, start in request.starts.items():
            _chunk(robot_id, "starts robot id")
            _cell(start.cell, f"starts[{robot_id}].cell")
            _cell(start.standing, f"starts[{robot_id}].standing")
            _float(start.remaining_cost, f"starts[{robot_id}].remaining")
        _set(self, "reply_version", _int(self.reply_version, "reply_version", 1, MAX_COUNT))
        bases = dict(self.bases)
        for robot_id, base in bases.items():
            if robot_id not in request.starts:
                raise ProtocolError(f"a base for robot {robot_id!r}, which is not asked")
            _int(base, f"starts[{robot_id}].base")
        _set(self, "bases", bases)

    def _fields(self) -> dict[str, Any]:
        r = self.request
        starts = {}
        for rid, s in r.starts.items():
            start = {"cell": list(s.cell), "standing": list(s.standing), "remaining": s.remaining_cost,
                     "modified": s.modified}
            if rid in self.bases:
                start["base"] = self.bases[rid]
            starts[rid] = start
        fields = {"round": r.round, "tasks": [list(c) for c in r.tasks], "occupied": [list(c) for c in r.occupied],
                  "starts": starts}
        if r.tails:
            fields["tails"] = [[list(c) for c in tail] for tail in r.tails]
        if self.reply_version != 1:
            fields["reply_version"] = self.reply_version
        return _with_instance(fields, self.instance)

    @classmethod
    def decode_for(cls, data: Any, robot_id: str) -> CostQuery:
        """Decode only what ``robot_id`` needs: its own route start (the others are left out, unread).

        Every agent reads every request, so reading all N starts would cost
        O(N) per agent and O(N^2) in total.
        """
        return cls._decode(data, None, only=robot_id)

    @classmethod
    def _from_body(cls, body: _Body, only: str | None = None) -> CostQuery:
        from .cost_source import CostRequest, RouteStart
        starts_in = body.required("starts")
        if not isinstance(starts_in, dict):
            raise ProtocolError("starts must be a map from robot id to route start")
        if len(starts_in) > MAX_ROBOTS:
            raise ProtocolError(f"starts has {len(starts_in)} robots, more than {MAX_ROBOTS}")
        if only is not None:
            starts_in = {only: starts_in[only]} if only in starts_in else {}
        starts, bases = {}, {}
        for robot_id, start in starts_in.items():
            _chunk(robot_id, "starts robot id")
            if not isinstance(start, dict):
                raise ProtocolError(f"starts[{robot_id}] must be a map")
            s = _Body(start, f"starts[{robot_id}]")
            starts[robot_id] = RouteStart(
                cell=_cell(s.required("cell"), f"starts[{robot_id}].cell"),
                remaining_cost=_float(s.optional("remaining", 0.0), f"starts[{robot_id}].remaining"),
                modified=_bool(s.optional("modified", False), f"starts[{robot_id}].modified"),
                standing=_cell(s.optional("standing", s.required("cell")), f"starts[{robot_id}].standing"))
            if s.optional("base") is not None:
                bases[robot_id] = _int(s.optional("base"), f"starts[{robot_id}].base")
        tasks = _cells(body.required("tasks"), "tasks", MAX_TASKS)
        request = CostRequest.of_checked(_int(body.required("round"), "round"), tasks, starts,
                                         _cells(body.optional("occupied", []), "occupied"),
                                         _tails(body.optional("tails"), len(tasks)))
        # Every field is checked above, each exactly as __post_init__ checks it: skip checking them
        # twice (every agent decodes every request; the tasks' check is most of the decode).
        query = object.__new__(cls)
        for name, value in (("request", request), ("instance", _instance(body.optional("instance"))),
                            ("bases", bases),
                            ("reply_version", _int(body.optional("reply_version", 1), "reply_version", 1, MAX_COUNT))):
            _set(query, name, value)
        return query


@dataclass(frozen=True, eq=False)
class CostReply(Message):
    """One robot's answer to a cost request: its (M+1)x(M+1) travel-time matrix, whole (``matrix``)
    or, in reply layout 2, as a `CostDelta` against the matrix the coordinator holds (``delta``).

    ``compact`` (layout 2) sends whole-number arrays as unsigned integers; it
    is how the reply is encoded, not part of what it says."""

    TYPE: ClassVar[str] = "cost_reply"

    robot_id: str
    round: int
    matrix: np.ndarray | None = None
    delta: CostDelta | None = None
    compact: bool = False

    def __post_init__(self) -> None:
        from .cost_delta import CostDelta
        _set(self, "robot_id", _chunk(self.robot_id, "robot_id"))
        _set(self, "round", _int(self.round, "round"))
        if (self.matrix is None) == (self.delta is None):
            raise ProtocolError("a cost reply carries exactly one of matrix and delta")
        if self.matrix is not None:
            _set(self, "matrix", _matrix(self.matrix, "matrix"))
        elif not isinstance(self.delta, CostDelta):
            raise ProtocolError(f"delta must be a CostDelta, got {type(self.delta).__name__}")
        elif self.delta.side > MAX_MATRIX_SIDE:
            raise ProtocolError(f"delta side must be at most {MAX_MATRIX_SIDE}, got {self.delta.side}")
        else:
            _int(self.delta.base, "delta.base")

    def __eq__(self, other: object) -> bool:
        if not (isinstance(other, CostReply) and (self.robot_id, self.round) == (other.robot_id, other.round)):
            return False
        if self.matrix is None or other.matrix is None:
            return self.delta == other.delta
        return np.array_equal(self.matrix, other.matrix)

    def _fields(self) -> dict[str, Any]:
        fields: dict[str, Any] = {"id": self.robot_id, "round": self.round}
        if self.matrix is not None:
            fields["matrix"] = _array_to_wire(self.matrix, self.compact)
            return fields
        delta = self.delta
        fields["delta"] = {"base": delta.base, "rows": _array_to_wire(delta.rows, self.compact),
                           "cols": _array_to_wire(delta.cols, self.compact),
                           "from": _array_to_wire_index(delta.source)}
        return fields

    @classmethod
    def _from_body(cls, body: _Body) -> CostReply:
        from .cost_delta import CostDelta
        robot_id, round_ = body.required("id"), body.required("round")
        if "delta" not in body.body:
            return cls(robot_id, round_, _array_from_wire(body.required("matrix"), "matrix"))
        value = body.required("delta")
        if not isinstance(value, dict):
            raise ProtocolError("delta must be a map with base, from, rows and cols")
        d = _Body(value, "delta")
        source = _array_from_wire(d.required("from"), "delta.from", INDEX_DTYPES, ndim=1, least=0)
        rows = _array_from_wire(d.required("rows"), "delta.rows", least=1)
        cols = _array_from_wire(d.required("cols"), "delta.cols", least=0)
        try:
            # CostDelta checks the values (>= 0 or inf, shapes); `_array_from_wire` has checked the
            # dtypes and sides (at most MAX_MATRIX_SIDE): each check once.
            delta = CostDelta(_int(d.required("base"), "delta.base"), source, rows, cols)
        except ValueError as error:
            if isinstance(error, ProtocolError):
                raise
            raise ProtocolError(f"delta: {error}") from None
        return cls(robot_id, round_, delta=delta, compact=True)


@dataclass(frozen=True)
class Plan(Message):
    """One robot's cells for the coming timesteps: ``cells[k]`` is where it stands at ``start_t + k``."""

    TYPE: ClassVar[str] = "plan"

    robot_id: str
    round: int
    start_t: int
    cells: tuple[Coord, ...]
    instance: str | None = None

    def __post_init__(self) -> None:
        _set(self, "robot_id", _chunk(self.robot_id, "robot_id"))
        _set(self, "instance", _instance(self.instance))
        _set(self, "round", _int(self.round, "round"))
        _set(self, "start_t", _int(self.start_t, "start_t"))
        _set(self, "cells", _cells(self.cells, "cells"))

    def cell_at(self, t: int) -> Coord | None:
        """The planned cell at timestep ``t``; the last cell after the plan ends; None before it starts."""
        if t < self.start_t or not self.cells:
            return None
        return self.cells[min(t - self.start_t, len(self.cells) - 1)]

    def _fields(self) -> dict[str, Any]:
        return _with_instance({"id": self.robot_id, "round": self.round, "start_t": self.start_t,
                               "cells": [list(c) for c in self.cells]}, self.instance)

    @classmethod
    def _from_body(cls, body: _Body) -> Plan:
        return cls(body.required("id"), body.required("round"), body.required("start_t"), body.required("cells"),
                   body.optional("instance"))


@dataclass(frozen=True)
class ClockTick(Message):
    """The mission clock: every robot moves to its planned cell for timestep ``t``, except the robots
    named in ``moves``, which go to the cell given there instead (execution by the plan's order of
    passage, tsotan_dist/execution.py: a robot behind its plan, or one held back; omitted when empty)."""

    TYPE: ClassVar[str] = "clock"

    t: int
    instance: str | None = None
    moves: tuple[tuple[str, Coord], ...] = ()

    def __post_init__(self) -> None:
        _set(self, "t", _int(self.t, "t"))
        _set(self, "instance", _instance(self.instance))
        moves = tuple(self.moves.items()) if isinstance(self.moves, dict) else self.moves
        if not isinstance(moves, (list, tuple)) or len(moves) > MAX_ROBOTS or \
                not all(isinstance(move, (list, tuple)) and len(move) == 2 for move in moves):
            raise ProtocolError(f"moves must map at most {MAX_ROBOTS} robot ids to cells")
        _set(self, "moves", tuple(sorted((_chunk(robot_id, "moves robot_id"), _cell(cell, "moves cell"))
                                         for robot_id, cell in moves)))

    def cell_for(self, robot_id: str) -> Coord | None:
        """The cell ``robot_id`` is told to go to instead of its planned one, or None."""
        return dict(self.moves).get(robot_id)

    def _fields(self) -> dict[str, Any]:
        fields = {"t": self.t}
        if self.moves:
            fields["moves"] = {robot_id: list(cell) for robot_id, cell in self.moves}
        return _with_instance(fields, self.instance)

    @classmethod
    def _from_body(cls, body: _Body) -> ClockTick:
        moves = body.optional("moves", {})
        if not isinstance(moves, dict):
            raise ProtocolError("moves must be a map of robot ids to cells")
        return cls(body.required("t"), body.optional("instance"), tuple(moves.items()))


@dataclass(frozen=True)
class RobotState(Message):
    """Where a robot stands at timestep ``t`` (reported after each clock tick); ``stalled``: how many
    ticks from t + 1 on its driver cannot move (0, omitted, when it can move at t + 1)."""

    TYPE: ClassVar[str] = "state"

    robot_id: str
    t: int
    cell: Coord
    instance: str | None = None
    stalled: int = 0

    def __post_init__(self) -> None:
        _set(self, "robot_id", _chunk(self.robot_id, "robot_id"))
        _set(self, "t", _int(self.t, "t"))
        _set(self, "cell", _cell(self.cell, "cell"))
        _set(self, "instance", _instance(self.instance))
        _set(self, "stalled", _int(self.stalled, "stalled"))

    def _fields(self) -> dict[str, Any]:
        fields = {"id": self.robot_id, "t": self.t, "cell": list(self.cell)}
        if self.stalled:
            fields["stalled"] = self.stalled
        return _with_instance(fields, self.instance)

    @classmethod
    def _from_body(cls, body: _Body) -> RobotState:
        return cls(body.required("id"), body.required("t"), body.required("cell"), body.optional("instance"),
                   body.optional("stalled", 0))


@dataclass(frozen=True)
class OccupiedCells(Message):
    """Cells blocked by failed or deadlocked robots, as of timestep ``t`` (the full set, not a delta)."""

    TYPE: ClassVar[str] = "occupied"

    t: int
    cells: tuple[Coord, ...]
    instance: str | None = None

    def __post_init__(self) -> None:
        _set(self, "t", _int(self.t, "t"))
        _set(self, "cells", tuple(sorted(set(_cells(self.cells, "cells")))))
        _set(self, "instance", _instance(self.instance))

    def _fields(self) -> dict[str, Any]:
        return _with_instance({"t": self.t, "cells": [list(c) for c in self.cells]}, self.instance)

    @classmethod
    def _from_body(cls, body: _Body) -> OccupiedCells:
        return cls(body.required("t"), body.required("cells"), body.optional("instance"))


# -- tasks -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TaskSubmit(Message):
    """A task from a generator: ``{"x": .., "y": .., "id": optional}``, or a task of several errands
    visited in order, ``{"errands": [[x, y], ...], "id": optional}`` (JSON or msgpack).

    ``errands`` is ``()`` for a one-cell task; given, ``x`` and ``y`` are its first errand."""

    TYPE: ClassVar[str] = "task_submit"
    ACCEPTS_JSON: ClassVar[bool] = True
    LENIENT: ClassVar[bool] = True

    x: int | None
    y: int | None
    task_id: str | None = None
    errands: tuple[Coord, ...] = ()

    def __post_init__(self) -> None:
        if self.errands != ():    # given (even empty): checked
            errands = _errands(self.errands, "errands")
            if (self.x, self.y) not in ((None, None), errands[0]):
                raise ProtocolError(f"x, y ({self.x}, {self.y}) is not the first errand {list(errands[0])}")
            _set(self, "x", errands[0][0])
            _set(self, "y", errands[0][1])
            _set(self, "errands", errands if len(errands) > 1 else ())
        _set(self, "x", _int(self.x, "x", 0, MAX_COORD))
        _set(self, "y", _int(self.y, "y", 0, MAX_COORD))
        if self.task_id is not None:
            _set(self, "task_id", _chunk(self.task_id, "id"))

    @property
    def cell(self) -> Coord:
        return (self.x, self.y)

    @property
    def chain(self) -> tuple[Coord, ...]:
        """Every errand, in order (the one cell of a one-cell task)."""
        return self.errands or (self.cell,)

    def _fields(self) -> dict[str, Any]:
        where = {"errands": [list(c) for c in self.errands]} if self.errands else {"x": self.x, "y": self.y}
        return {**where, **({"id": self.task_id} if self.task_id is not None else {})}

    @classmethod
    def _from_body(cls, body: _Body) -> TaskSubmit:
        errands = body.optional("errands")
        if errands is not None:
            return cls(body.optional("x"), body.optional("y"), body.optional("id"), errands)
        return cls(body.required("x"), body.required("y"), body.optional("id"))


@dataclass(frozen=True)
class TaskReply(Message):
    """The answer to a submission: ``accepted`` with the task id, or ``rejected`` with a reason."""

    TYPE: ClassVar[str] = "task_reply"
    ACCEPTS_JSON: ClassVar[bool] = True
    LENIENT: ClassVar[bool] = True

    status: str
    task_id: str | None = None
    cell: Coord | None = None
    reason: str | None = None
    errands: tuple[Coord, ...] = ()     # a task of several errands: all of them (first one ``cell``)

    def __post_init__(self) -> None:
        _choice(self.status, "status", REPLY_STATUSES)
        if self.errands:
            _set(self, "errands", _errands(self.errands, "errands"))
        if self.task_id is not None:
            _set(self, "task_id", _chunk(self.task_id, "id"))
        if self.cell is not None:
            _set(self, "cell", _cell(self.cell, "cell"))
        if self.reason is not None:
            _set(self, "reason", _text(self.reason, "reason"))
        if self.status == "accepted" and self.task_id is None:
            raise ProtocolError("an accepted reply needs a task id")
        if self.status == "rejected" and not self.reason:
            raise ProtocolError("a rejected reply needs a reason")

    @property
    def accepted(self) -> bool:
        return self.status == "accepted"

    @classmethod
    def accept(cls, task_id: str, cell: Coord, errands: tuple[Coord, ...] = ()) -> TaskReply:
        return cls("accepted", task_id, cell, errands=errands)

    @classmethod
    def reject(cls, reason: str, task_id: str | None = None, cell: Coord | None = None,
               errands: tuple[Coord, ...] = ()) -> TaskReply:
        return cls("rejected", task_id, cell, reason[:MAX_TEXT], errands)

    def _fields(self) -> dict[str, Any]:
        out: dict[str, Any] = {"status": self.status}
        if self.task_id is not None:
            out["id"] = self.task_id
        if self.cell is not None:
            out["cell"] = list(self.cell)
        if self.reason is not None:
            out["reason"] = self.reason
        if self.errands:
            out["errands"] = [list(c) for c in self.errands]
        return out

    @classmethod
    def _from_body(cls, body: _Body) -> TaskReply:
        return cls(body.required("status"), body.optional("id"), body.optional("cell"), body.optional("reason"),
                   body.optional("errands", ()))


@dataclass(frozen=True)
class TaskEvent(Message):
    """Something happened to a task: accepted, assigned (to ``robot``), errand (``robot`` reached its
    ``errand``-th errand, not the last), completed (by ``robot``), reopened (``robot`` handed it back
    opened: its errands restart at the first), rejected. ``errands``: a task of several errands, all of
    them (first one ``cell``), on its accepted event."""

    TYPE: ClassVar[str] = "task_event"

    event: str
    task_id: str
    cell: Coord
    t: int
    robot: str | None = None
    reason: str | None = None
    errands: tuple[Coord, ...] = ()
    errand: int | None = None

    def __post_init__(self) -> None:
        if self.errands:
            _set(self, "errands", _errands(self.errands, "errands"))
        if self.errand is not None:
            _set(self, "errand", _int(self.errand, "errand", 1, MAX_ERRANDS))
        if self.event == "errand" and self.errand is None:
            raise ProtocolError("an errand event needs the errand's number")
        _choice(self.event, "event", TASK_EVENTS)
        _set(self, "task_id", _chunk(self.task_id, "task id"))
        _set(self, "cell", _cell(self.cell, "cell"))
        _set(self, "t", _int(self.t, "t"))
        if self.robot is not None:
            _set(self, "robot", _chunk(self.robot, "robot"))
        if self.reason is not None:
            _set(self, "reason", _text(self.reason, "reason"))
        if self.event in ("assigned", "errand", "completed", "reopened") and self.robot is None:
            raise ProtocolError(f"a {self.event} event needs a robot")
        if self.event == "rejected" and not self.reason:
            raise ProtocolError("a rejected event needs a reason")

    def _fields(self) -> dict[str, Any]:
        out: dict[str, Any] = {"event": self.event, "id": self.task_id, "cell": list(self.cell), "t": self.t}
        if self.robot is not None:
            out["robot"] = self.robot
        if self.reason is not None:
            out["reason"] = self.reason
        if self.errands:
            out["errands"] = [list(c) for c in self.errands]
        if self.errand is not None:
            out["errand"] = self.errand
        return out

    @classmethod
    def _from_body(cls, body: _Body) -> TaskEvent:
        return cls(body.required("event"), body.required("id"), body.required("cell"), body.required("t"),
                   body.optional("robot"), body.optional("reason"), body.optional("errands", ()),
                   body.optional("errand"))


@dataclass(frozen=True)
class TaskCancel(Message):
    """Cancel a submitted task: ``{"id": ..}`` (JSON or msgpack), on ``tasks/cancel``."""

    TYPE: ClassVar[str] = "task_cancel"
    ACCEPTS_JSON: ClassVar[bool] = True
    LENIENT: ClassVar[bool] = True

    task_id: str

    def __post_init__(self) -> None:
        _set(self, "task_id", _chunk(self.task_id, "id"))

    def _fields(self) -> dict[str, Any]:
        return {"id": self.task_id}

    @classmethod
    def _from_body(cls, body: _Body) -> TaskCancel:
        return cls(body.required("id"))


@dataclass(frozen=True)
class TaskCancelReply(Message):
    """The answer to a cancellation: ``cancelled`` (now or before), ``done`` (completed before it could
    be), or ``unknown`` (no such task, a rejected one, or an unreadable request), with a reason."""

    TYPE: ClassVar[str] = "task_cancel_reply"
    ACCEPTS_JSON: ClassVar[bool] = True
    LENIENT: ClassVar[bool] = True

    status: str
    task_id: str | None = None
    reason: str | None = None
    t: int | None = None

    def __post_init__(self) -> None:
        _choice(self.status, "status", CANCEL_STATUSES)
        if self.task_id is not None:
            _set(self, "task_id", _chunk(self.task_id, "id"))
        if self.reason is not None:
            _set(self, "reason", _text(self.reason[:MAX_TEXT], "reason"))
        if self.t is not None:
            _set(self, "t", _int(self.t, "t"))

    def _fields(self) -> dict[str, Any]:
        out: dict[str, Any] = {"status": self.status}
        for name, value in (("id", self.task_id), ("reason", self.reason), ("t", self.t)):
            if value is not None:
                out[name] = value
        return out

    @classmethod
    def _from_body(cls, body: _Body) -> TaskCancelReply:
        return cls(body.required("status"), body.optional("id"), body.optional("reason"), body.optional("t"))


# -- mission ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MissionStatus(Message):
    """Progress for a live display: task counts, the assignment makespan J and the lower bound Ω."""

    TYPE: ClassVar[str] = "status"

    t: int
    done: int
    pending: int
    rejected: int
    assignment_makespan: float | None = None   # J of the current assignment (inf: a task is unreachable)
    omega: float | None = None                 # the tracked lower bound Ω
    robots_alive: int | None = None            # robots the coordinator counts as alive
    notice: str | None = None                  # something a display must show, e.g. "no robot alive: ..."

    def __post_init__(self) -> None:
        _set(self, "t", _int(self.t, "t"))
        for name in ("done", "pending", "rejected"):
            _set(self, name, _int(getattr(self, name), name, 0, MAX_COUNT))
        for name in ("assignment_makespan", "omega"):
            if getattr(self, name) is not None:
                _set(self, name, _float(getattr(self, name), name, allow_inf=True))
        if self.robots_alive is not None:
            _set(self, "robots_alive", _int(self.robots_alive, "robots_alive", 0, MAX_ROBOTS))
        if self.notice is not None:
            _set(self, "notice", _text(self.notice, "notice"))

    def _fields(self) -> dict[str, Any]:
        out = {"t": self.t, "done": self.done, "pending": self.pending, "rejected": self.rejected,
               "assignment_makespan": self.assignment_makespan, "omega": self.omega}
        if self.robots_alive is not None:
            out["robots_alive"] = self.robots_alive
        if self.notice is not None:
            out["notice"] = self.notice
        return out

    @classmethod
    def _from_body(cls, body: _Body) -> MissionStatus:
        return cls(body.required("t"), body.required("done"), body.required("pending"), body.required("rejected"),
                   body.optional("assignment_makespan"), body.optional("omega"), body.optional("robots_alive"),
                   body.optional("notice"))


@dataclass(frozen=True)
class MissionInfo(Message):
    """What a display needs to draw a mission and that no other message says: its map and parameters."""

    TYPE: ClassVar[str] = "mission_info"

    mission: str
    rows: tuple[str, ...]        # MovingAI letters, rows[y][x]
    gamma: float
    method: str
    planning_window: int
    execution_horizon: int
    tick_s: float = 0.0

    def __post_init__(self) -> None:
        _set(self, "mission", _chunk(self.mission, "mission"))
        rows = self.rows
        if not isinstance(rows, (list, tuple)) or not 1 <= len(rows) <= MAX_COORD + 1:
            raise ProtocolError(f"rows must be a list of 1 to {MAX_COORD + 1} strings")
        width = len(rows[0]) if isinstance(rows[0], str) else 0
        for y, row in enumerate(rows):
            if not isinstance(row, str) or len(row) != width or not 1 <= width <= MAX_COORD + 1:
                raise ProtocolError(f"rows[{y}] must be a string of {width or 'at least 1'} map letters")
            if not MAP_LETTERS.issuperset(row):
                raise ProtocolError(f"rows[{y}] has letters outside {''.join(sorted(MAP_LETTERS))!r}")
        _set(self, "rows", tuple(rows))
        _set(self, "gamma", _float(self.gamma, "gamma", 1.0))
        _set(self, "method", _text(self.method, "method", 32))
        _set(self, "planning_window", _int(self.planning_window, "planning_window", 1))
        _set(self, "execution_horizon", _int(self.execution_horizon, "execution_horizon", 1))
        _set(self, "tick_s", _float(self.tick_s, "tick_s"))

    def _fields(self) -> dict[str, Any]:
        return {"mission": self.mission, "rows": list(self.rows), "gamma": self.gamma, "method": self.method,
                "planning_window": self.planning_window, "execution_horizon": self.execution_horizon,
                "tick_s": self.tick_s}

    @classmethod
    def _from_body(cls, body: _Body) -> MissionInfo:
        return cls(body.required("mission"), body.required("rows"), body.required("gamma"), body.required("method"),
                   body.required("planning_window"), body.required("execution_horizon"),
                   body.optional("tick_s", 0.0))


MISSION_EVENT_KINDS = ("robot_failed", "robot_rejoined", "deadlock", "complete_reassignment", "late_tick",
                       "invariant_violated")


@dataclass(frozen=True)
class MissionEvent(Message):
    """Something a display's events panel lists that no task event says (on ``events``)."""

    TYPE: ClassVar[str] = "mission_event"

    t: int
    kind: str                          # MISSION_EVENT_KINDS
    robot: str | None = None
    text: str | None = None            # the reason, or what happened, in words

    def __post_init__(self) -> None:
        _set(self, "t", _int(self.t, "t"))
        _choice(self.kind, "kind", MISSION_EVENT_KINDS)
        if self.robot is not None:
            _set(self, "robot", _chunk(self.robot, "robot"))
        if self.text is not None:
            _set(self, "text", _text(self.text[:MAX_TEXT], "text"))
        if self.kind in ("robot_failed", "robot_rejoined", "deadlock") and self.robot is None:
            raise ProtocolError(f"a {self.kind} event needs a robot")

    def _fields(self) -> dict[str, Any]:
        out: dict[str, Any] = {"t": self.t, "kind": self.kind}
        if self.robot is not None:
            out["robot"] = self.robot
        if self.text is not None:
            out["text"] = self.text
        return out

    @classmethod
    def _from_body(cls, body: _Body) -> MissionEvent:
        return cls(body.required("t"), body.required("kind"), body.optional("robot"), body.optional("text"))


SNAPSHOT_ROBOT_STATES = ("moving", "parked", "deadlocked", "failed")
SNAPSHOT_TASK_STATES = ("pending", "assigned", "done", "rejected", "cancelled")
MAX_SNAPSHOT_TASKS = 1_000_000


@dataclass(frozen=True)
class SnapshotRobot:
    """One robot in a `MissionSnapshot`: as the coordinator counts it at the snapshot's timestep."""

    robot_id: str
    cell: Coord
    state: str                                  # SNAPSHOT_ROBOT_STATES
    route: tuple[str, ...] = ()                 # its tasks, in order
    failed_at: int | None = None
    plan_t: int = 0                             # its plan in force: the cells from timestep plan_t on
    plan: tuple[Coord, ...] = ()

    def __post_init__(self) -> None:
        _set(self, "robot_id", _chunk(self.robot_id, "robot id"))
        _set(self, "cell", _cell(self.cell, "cell"))
        _choice(self.state, "state", SNAPSHOT_ROBOT_STATES)
        if not isinstance(self.route, (list, tuple)) or len(self.route) > MAX_TASKS:
            raise ProtocolError(f"route must be a list of at most {MAX_TASKS} task ids")
        _set(self, "route", tuple(_chunk(task_id, "route[]") for task_id in self.route))
        if self.failed_at is not None:
            _set(self, "failed_at", _int(self.failed_at, "failed_at"))
        _set(self, "plan_t", _int(self.plan_t, "plan_t"))
        _set(self, "plan", _cells(self.plan, "plan"))

    def to_wire(self) -> dict[str, Any]:
        return {"id": self.robot_id, "cell": list(self.cell), "state": self.state, "route": list(self.route),
                "failed_at": self.failed_at, "plan_t": self.plan_t, "plan": [list(c) for c in self.plan]}

    @classmethod
    def from_wire(cls, value: Any) -> SnapshotRobot:
        if not isinstance(value, dict):
            raise ProtocolError("robots[] must be maps")
        body = _Body(value, "robot")
        return cls(body.required("id"), body.required("cell"), body.required("state"), body.optional("route", ()),
                   body.optional("failed_at"), body.optional("plan_t", 0), body.optional("plan", ()))


@dataclass(frozen=True)
class SnapshotTask:
    """One task in a `MissionSnapshot`; `ended_at` is when it was done or cancelled."""

    task_id: str
    cell: Coord | None
    state: str                                  # SNAPSHOT_TASK_STATES
    released_at: int = 0
    robot: str | None = None                    # assigned to, or done by
    ended_at: int | None = None
    reason: str | None = None                   # why it was rejected

    def __post_init__(self) -> None:
        # A rejected submission is kept under an id of its own (`<id>.rejected<n>`): text, not a key chunk.
        _set(self, "task_id", _text(self.task_id, "task id"))
        if self.cell is not None:
            _set(self, "cell", _cell(self.cell, "cell"))
        _choice(self.state, "state", SNAPSHOT_TASK_STATES)
        _set(self, "released_at", _int(self.released_at, "released_at"))
        if self.robot is not None:
            _set(self, "robot", _chunk(self.robot, "robot"))
        if self.ended_at is not None:
            _set(self, "ended_at", _int(self.ended_at, "ended_at"))
        if self.reason is not None:
            _set(self, "reason", _text(self.reason[:MAX_TEXT], "reason"))

    def to_wire(self) -> dict[str, Any]:
        return {"id": self.task_id, "cell": list(self.cell) if self.cell is not None else None, "state": self.state,
                "released_at": self.released_at, "robot": self.robot, "ended_at": self.ended_at,
                "reason": self.reason}

    @classmethod
    def from_wire(cls, value: Any) -> SnapshotTask:
        if not isinstance(value, dict):
            raise ProtocolError("tasks[] must be maps")
        body = _Body(value, "task")
        return cls(body.required("id"), body.optional("cell"), body.required("state"), body.optional("released_at", 0),
                   body.optional("robot"), body.optional("ended_at"), body.optional("reason"))


@dataclass(frozen=True)
class MissionSnapshot(Message):
    """The whole mission as the coordinator holds it after timestep ``t``, the reply to a `get` on
    ``snapshot``: what a display that joins late applies first, before the stream."""

    TYPE: ClassVar[str] = "snapshot"

    t: int
    status: MissionStatus
    robots: tuple[SnapshotRobot, ...] = ()
    tasks: tuple[SnapshotTask, ...] = ()
    occupied: tuple[Coord, ...] = ()
    history: tuple[tuple[int, float | None, float | None], ...] = ()   # (t, J, Ω) of every status so far
    cancelled: int = 0

    def __post_init__(self) -> None:
        _set(self, "t", _int(self.t, "t"))
        if not isinstance(self.status, MissionStatus):
            raise ProtocolError("status must be a status message")
        if not isinstance(self.robots, (list, tuple)) or len(self.robots) > MAX_ROBOTS:
            raise ProtocolError(f"robots must be a list of at most {MAX_ROBOTS}")
        _set(self, "robots", tuple(r if isinstance(r, SnapshotRobot) else SnapshotRobot.from_wire(r)
                                   for r in self.robots))
        if not isinstance(self.tasks, (list, tuple)) or len(self.tasks) > MAX_SNAPSHOT_TASKS:
            raise ProtocolError(f"tasks must be a list of at most {MAX_SNAPSHOT_TASKS}")
        _set(self, "tasks", tuple(task if isinstance(task, SnapshotTask) else SnapshotTask.from_wire(task)
                                  for task in self.tasks))
        _set(self, "occupied", _cells(self.occupied, "occupied"))
        if not isinstance(self.history, (list, tuple)) or len(self.history) > MAX_SNAPSHOT_TASKS:
            raise ProtocolError("history must be a list of [t, J, omega]")
        points = []
        for point in self.history:
            if not isinstance(point, (list, tuple)) or len(point) != 3:
                raise ProtocolError("history[] must be [t, J, omega]")
            points.append((_int(point[0], "history t"),
                           None if point[1] is None else _float(point[1], "history J", allow_inf=True),
                           None if point[2] is None else _float(point[2], "history omega", allow_inf=True)))
        _set(self, "history", tuple(points))
        _set(self, "cancelled", _int(self.cancelled, "cancelled", 0, MAX_COUNT))

    def _fields(self) -> dict[str, Any]:
        return {"t": self.t, "status": self.status._fields(), "robots": [r.to_wire() for r in self.robots],
                "tasks": [task.to_wire() for task in self.tasks], "occupied": [list(c) for c in self.occupied],
                "history": [list(point) for point in self.history], "cancelled": self.cancelled}

    @classmethod
    def _from_body(cls, body: _Body) -> MissionSnapshot:
        status = body.required("status")
        if not isinstance(status, dict):
            raise ProtocolError("status must be a map")
        inner = _Body(status, "status")
        return cls(body.required("t"),
                   MissionStatus(inner.required("t"), inner.required("done"), inner.required("pending"),
                                 inner.required("rejected"), inner.optional("assignment_makespan"),
                                 inner.optional("omega"), inner.optional("robots_alive"), inner.optional("notice")),
                   body.optional("robots", ()), body.optional("tasks", ()), body.optional("occupied", ()),
                   body.optional("history", ()), body.optional("cancelled", 0))


@dataclass(frozen=True)
class Shutdown(Message):
    """Every agent of the mission run ``instance`` exits (on ``control``).

    Strict: ``v`` and ``type`` are required even in JSON (any map must not read
    as a shutdown), and an agent only obeys one that names its own instance."""

    TYPE: ClassVar[str] = "shutdown"
    ACCEPTS_JSON: ClassVar[bool] = True

    reason: str = "mission over"
    instance: str | None = None

    def __post_init__(self) -> None:
        _set(self, "reason", _text(self.reason, "reason"))
        _set(self, "instance", _instance(self.instance))

    def _fields(self) -> dict[str, Any]:
        return _with_instance({"reason": self.reason}, self.instance)

    @classmethod
    def _from_body(cls, body: _Body) -> Shutdown:
        return cls(body.optional("reason", "mission over"), body.optional("instance"))


MESSAGE_TYPES: Mapping[str, type[Message]] = {cls.TYPE: cls for cls in (
    RobotHello, CostQuery, CostReply, Plan, ClockTick, RobotState, OccupiedCells,
    TaskSubmit, TaskReply, TaskEvent, TaskCancel, TaskCancelReply, MissionStatus, MissionInfo, MissionEvent,
    MissionSnapshot, Shutdown)}


def decode_message(data: Any, encoding: object = None) -> Message:
    """Decode a message of any type, dispatching on its ``type`` field (msgpack only)."""
    body = _load(data, encoding, allow_json=False)
    cls = MESSAGE_TYPES.get(body.get("type")) if isinstance(body.get("type"), str) else None
    if cls is None:
        raise ProtocolError(f"unknown message type {body.get('type')!r}")
    return cls.decode(data, encoding)
