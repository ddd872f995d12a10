"""Which DBC message carries which sample type, and how sample fields map to its signals.

This is the semantic half of the codec (field <-> signal name, flag bits, modulo wrapping);
the bit layout, scaling and ranges come from the DBC through :mod:`fastcodec`. A DBC used with
semiactive must have exactly these messages and signals (IDs, layout, scaling, ranges and
cycle times are free); :func:`semiactive.firmware_interface.codec.load_database` checks it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, TypeVar

from semiactive.firmware_interface.frames import (
    SYNC_CYCLE_MODULUS,
    SYNC_ECHO_MODULUS,
    AmplifierFault,
    AmplifierStatus,
    BusAlarm,
    BusHealth,
    ControllerMode,
    ControllerStatus,
    DamperCommand,
    ImuSample,
    Sample,
    SpeedSample,
    SyncFrame,
    TravelSample,
    WheelLoadSample,
)

Values = tuple[Any, ...]
T = TypeVar("T")

_SUFFIX = ("FL", "FR", "RL", "RR")

# AmplifierFault bits in the order of the AMP_Fault* signals.
_AMP_FAULTS: tuple[tuple[str, AmplifierFault], ...] = (
    ("AMP_FaultCmdTimeout", AmplifierFault.COMMAND_TIMEOUT),
    ("AMP_FaultCmdInvalid", AmplifierFault.COMMAND_INVALID),
    ("AMP_FaultOvercurrent", AmplifierFault.OVERCURRENT),
    ("AMP_FaultOpenCoil", AmplifierFault.OPEN_COIL),
    ("AMP_FaultOvertemp", AmplifierFault.OVERTEMPERATURE),
    ("AMP_FaultUndervoltage", AmplifierFault.UNDERVOLTAGE),
)


def _corners(prefix: str) -> tuple[str, ...]:
    return tuple(prefix + s for s in _SUFFIX)


def slot_builder(cls: type[T]) -> Callable[..., T]:
    """A positional constructor for a frozen slots dataclass taking every field, in order.

    It fills the slots through their descriptors: the result equals ``cls(*fields)``, but
    skips the frozen ``__init__``'s per-field ``object.__setattr__`` calls, which cost about
    twice as much per decoded frame (tests/unit/test_fi_codec.py checks the equality).
    """
    fields: tuple[str, ...] = getattr(cls, "__slots__")  # noqa: B009 (mypy: no __slots__ on type)
    args = ", ".join(f"a{i}" for i in range(len(fields)))
    body = "".join(f"    s{i}(o, a{i})\n" for i in range(len(fields)))
    src = f"def build({args}):\n    o = new(cls)\n{body}    return o\n"
    ns: dict[str, Any] = {"new": object.__new__, "cls": cls}
    ns.update({f"s{i}": getattr(cls, f).__set__ for i, f in enumerate(fields)})
    exec(compile(src, f"<slot_builder:{cls.__name__}>", "exec"), ns)
    build: Callable[..., T] = ns["build"]
    return build


_new_imu = slot_builder(ImuSample)
_new_travel = slot_builder(TravelSample)
_new_sync = slot_builder(SyncFrame)
_new_command = slot_builder(DamperCommand)
_new_amp = slot_builder(AmplifierStatus)


@dataclass(frozen=True, slots=True)
class Binding:
    """A sample type bound to its message: ``to_values``/``from_values`` follow ``signals``.

    ``optional`` names signals added to a message after matrix files were in use (recorded
    drives carry their DBC): a matrix without one still loads, the value is not sent and reads
    as 0 (:meth:`for_signals`)."""

    sample_type: type[Any]
    message: str
    signals: tuple[str, ...]
    protected: bool
    to_values: Callable[[Any], Values]
    from_values: Callable[[Values], Any]
    optional: frozenset[str] = frozenset()

    def for_signals(self, present: set[str]) -> Binding:
        """This binding on a matrix whose message has the signals ``present``: the optional
        signals it lacks are left out of the values (and read back as 0)."""
        absent = [s for s in self.signals if s in self.optional and s not in present]
        if not absent:
            return self
        keep = [i for i, s in enumerate(self.signals) if s not in absent]
        width = len(self.signals)
        to_values, from_values = self.to_values, self.from_values

        def to_kept(sample: Any) -> Values:
            values = to_values(sample)
            return tuple(values[i] for i in keep)

        def from_kept(values: Values) -> Any:
            full: list[Any] = [0] * width
            for i, v in zip(keep, values, strict=True):
                full[i] = v
            return from_values(tuple(full))

        return replace(
            self,
            signals=tuple(self.signals[i] for i in keep),
            to_values=to_kept,
            from_values=from_kept,
        )


def _imu_to(s: ImuSample) -> Values:
    return (s.heave_accel, s.roll_rate, s.pitch_rate)


def _imu_from(v: Values) -> ImuSample:
    return _new_imu(v[0], v[1], v[2], 0.0, 0.0)


def _travel_to(s: TravelSample) -> Values:
    return tuple(s.travel)


def _travel_from(v: Values) -> TravelSample:
    return _new_travel(v)


def _speed_to(s: SpeedSample) -> Values:
    return (s.speed,)


def _speed_from(v: Values) -> SpeedSample:
    return SpeedSample(v[0])


def _load_to(s: WheelLoadSample) -> Values:
    return tuple(s.load)


def _load_from(v: Values) -> WheelLoadSample:
    return WheelLoadSample((float(v[0]), float(v[1]), float(v[2]), float(v[3])))


def _cmd_to(s: DamperCommand) -> Values:
    d = s.duty
    # bool and IntEnum go in as they are: the generated packer round()s them to int
    if s.sync_cycle is None:
        return (s.enable, s.mode, d[0], d[1], d[2], d[3], 0, 0)
    return (s.enable, s.mode, d[0], d[1], d[2], d[3], s.sync_cycle % SYNC_ECHO_MODULUS, 1)


def _cmd_from(v: Values) -> DamperCommand:
    return _new_command(
        (v[2], v[3], v[4], v[5]), bool(v[0]), ControllerMode(v[1]), v[6] if v[7] else None
    )


def _amp_to(s: AmplifierStatus) -> Values:
    faults = tuple(int(bool(s.faults & flag)) for _, flag in _AMP_FAULTS)
    channels = tuple(int(bool(c)) for c in s.channel_faults)
    return (*faults, int(not s.output_enabled), *channels, *s.current)


def _amp_from(v: Values) -> AmplifierStatus:
    faults = AmplifierFault.NONE
    for bit, (_, flag) in zip(v[:6], _AMP_FAULTS, strict=True):
        if bit:
            faults |= flag
    return _new_amp(
        (v[11], v[12], v[13], v[14]),
        faults,
        (bool(v[7]), bool(v[8]), bool(v[9]), bool(v[10])),
        not v[6],
    )


def _status_to(s: ControllerStatus) -> Values:
    dg = tuple(int(bool(x)) for x in s.degraded)
    return (int(s.mode), *dg, s.heartbeat % 256, *s.alpha, max(0, int(s.overruns)), int(s.log_down))


def _status_from(v: Values) -> ControllerStatus:
    return ControllerStatus(
        mode=ControllerMode(v[0]),
        alpha=(v[6], v[7], v[8], v[9]),
        overruns=v[10],
        heartbeat=v[5],
        degraded=(bool(v[1]), bool(v[2]), bool(v[3]), bool(v[4])),
        log_down=bool(v[11]),
    )


def _health_to(s: BusHealth) -> Values:
    # counts saturate at the signal's maximum (the packer clamps to the DBC range)
    return (int(s.alarm), s.foreign_frames, s.socket_drops, s.counter_gaps, s.rejected)


def _health_from(v: Values) -> BusHealth:
    return BusHealth(BusAlarm(v[0]), int(v[1]), int(v[2]), int(v[3]), int(v[4]))


def _sync_to(s: SyncFrame) -> Values:
    return (s.cycle % SYNC_CYCLE_MODULUS,)


def _sync_from(v: Values) -> SyncFrame:
    return _new_sync(v[0])


BINDINGS: tuple[Binding, ...] = (
    Binding(SyncFrame, "SYNC", ("SYNC_Cycle",), False, _sync_to, _sync_from),
    Binding(
        DamperCommand,
        "DAMPER_COMMAND",
        ("CMD_Enable", "CMD_Mode", *_corners("CMD_Duty"), "CMD_SyncEcho", "CMD_SyncEchoValid"),
        True,
        _cmd_to,
        _cmd_from,
    ),
    Binding(
        ImuSample,
        "IMU",
        ("IMU_HeaveAccel", "IMU_RollRate", "IMU_PitchRate"),
        True,
        _imu_to,
        _imu_from,
    ),
    Binding(TravelSample, "TRAVEL", _corners("TRV_Travel"), True, _travel_to, _travel_from),
    Binding(
        AmplifierStatus,
        "AMPLIFIER_STATUS",
        (
            *(name for name, _ in _AMP_FAULTS),
            "AMP_OutputDisabled",
            *_corners("AMP_ChannelFault"),
            *_corners("AMP_Current"),
        ),
        True,
        _amp_to,
        _amp_from,
    ),
    Binding(WheelLoadSample, "WHEEL_LOAD", _corners("WL_Load"), False, _load_to, _load_from),
    Binding(SpeedSample, "VEHICLE_SPEED", ("SPD_Speed",), False, _speed_to, _speed_from),
    Binding(
        ControllerStatus,
        "CONTROLLER_STATUS",
        (
            "CS_Mode",
            *_corners("CS_Degraded"),
            "CS_Heartbeat",
            *_corners("CS_Alpha"),
            "CS_Overruns",
            "CS_LogDown",
        ),
        False,
        _status_to,
        _status_from,
        optional=frozenset({"CS_LogDown"}),  # issue 25: after matrix files were recorded
    ),
    Binding(
        BusHealth,
        "BUS_HEALTH",
        ("BH_Alarm", "BH_ForeignFrames", "BH_SocketDrops", "BH_CounterGaps", "BH_Rejected"),
        False,
        _health_to,
        _health_from,
    ),
)

BINDING_BY_TYPE: dict[type[Any], Binding] = {b.sample_type: b for b in BINDINGS}


def binding_for(sample: Sample) -> Binding:
    """The binding of ``sample``'s type (TypeError for anything that is not a sample)."""
    try:
        return BINDING_BY_TYPE[type(sample)]
    except KeyError:
        raise TypeError(f"not a frame sample: {type(sample).__name__}") from None
