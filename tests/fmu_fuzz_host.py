"""A hostile FMU host for tests/test_fuzz_fmu.py, run in a subprocess so that a crash or a hang of the FMU is a
failed test, not the end of pytest.

    python tests/fmu_fuzz_host.py MODE MODEL VERSION SEED COUNT FMU_DIR [LAYOUT_JSON | REGRESSION_JSON]

MODE ``states``: serialized states of a running instance mutated — for a step-mode state every aligned 32-bit
word set to 0x7fffffff and every aligned 64-bit word to NaN, then COUNT seeded random mutations (edge values in
words, bit flips, byte runs, scaled values); COUNT/4 random ones of an initialization-mode and a terminated
state — each deserialized, set, stepped and read.
MODE ``calls``: COUNT seeded random call sequences (sets of hostile values, gets, steps of any size, life-cycle
calls in any order, state save/restore/serialize round trips).
MODE ``campaign`` (``campaign MODEL VERSION SEED COUNT FMU_DIR CALLS_SEED CALLS_COUNT``): ``states`` with SEED and
COUNT, then ``calls`` with CALLS_SEED and CALLS_COUNT on a fresh instance, in one process; it prints
``summary states <json>`` after the first and ``summary calls <json>`` after the second.
MODE ``regress``: the forged states REGRESSION_JSON lists (``{"layout": <fmu_state_layout output>, "cases":
[<a file of tests/data/regress/fmu/>, ...]}``: a field by name, resolved with the layout of this build), each
tried on a genuine step-mode state; one ``result <json>`` line per case (outcome, messages, instance usable).

Oracle: every call returns (an error status is fine) and logs a message when it fails; a Float64 read that
succeeds is finite; after every case the instance takes its genuine state back and steps. Before each case the
host prints ``case <n> <what>`` (flushed), so the last line names the case that crashed or hung; at the end it
prints ``summary <json>``. Exit 0 when the oracle held, 3 (with ``FAIL ...``) when not.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import random
import struct
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fmpy.fmi1 import FMICallException  # noqa: E402
from fmu_support import Slave  # noqa: E402

HEADER = 24 + 48  # magic + size, then the model token: the data start here
INT_EDGES = (0x7FFFFFFF, -1, -0x80000000, 0, 2, 17, 1 << 20)
F64_EDGES = (math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0, 5e-324, -1.0, 1e20)
OUTPUTS = {"FtoObserver": ("tau_ext", "p_hat"), "TwoLinkArm": ("q", "qd", "tau", "tau_d"),
           "FtoObserver_panda": ("tau_ext", "p_hat"), "Arm_panda": ("q", "qd", "tau", "tau_d")}


class OracleFailure(Exception):
    """The FMU did something a host must never see (a non-finite read, a silent failure, a lost instance)."""


class Host:
    def __init__(self, model: str, version: int, fmu_dir: str) -> None:
        import fmu_support

        fmu_support.built_fmus = lambda: {(m, v): Path(fmu_dir) / f"{m}-fmi{v}.fmu"  # type: ignore[assignment]
                                          for m in fmu_support.MODELS for v in fmu_support.VERSIONS}
        fmu_support.robot_fmus = lambda: {(m, v): Path(fmu_dir) / f"{m}-fmi{v}.fmu"  # type: ignore[assignment]
                                          for m in fmu_support.ROBOT_MODELS for v in fmu_support.VERSIONS}
        tables = os.environ.get("FTO_FUZZ_ROBOT_TABLES")
        if tables:  # the Panda's tables as the test made them (else made here from the URDF: pinocchio)
            models = pickle.loads(Path(tables).read_bytes())
            fmu_support.robot_models = lambda: models  # type: ignore[assignment]
        self.model, self.version = model, version
        self.s = Slave(model, version, "fuzz").instantiate()
        self.calls = 0
        self.failed_calls = 0
        self._output_vrs: list[int] | None = None
        self._output_count = 0

    # ------------------------------------------------------------------ calls under the oracle
    def call(self, fn: Any, *args: Any, **kwargs: Any) -> tuple[bool, Any]:
        """(True, result) or (False, None) when the FMU returned an error status — which must come with a
        logged error message."""
        before = len(self.s.messages)  # the log only grows: what this call logged is what follows `before`
        self.calls += 1
        try:
            return True, fn(*args, **kwargs)
        except FMICallException:
            self.failed_calls += 1
            if not any(status >= 3 for status, _ in self.s.messages[before:]):  # no error message of its own
                raise OracleFailure(f"{getattr(fn, '__name__', fn)}{args} failed without a logged message") from None
            return False, None

    def read_outputs(self) -> None:
        """All Float64 outputs in one get; when it succeeds every value must be finite."""
        ok, value = self.call(self._get_outputs)
        if ok and not all(math.isfinite(x) for x in value):
            raise OracleFailure(f"the outputs {OUTPUTS[self.model]} read {list(value)} with status OK")

    def _get_outputs(self) -> list[float]:
        if self._output_vrs is None:  # the table's value references do not change: listed once
            table = self.s.table
            if self.version == 3:
                self._output_vrs = [table.fmi3_vr(name) for name in OUTPUTS[self.model]]
                self._output_count = sum(table.var(n).size for n in OUTPUTS[self.model])
            else:
                self._output_vrs = [vr for vr, var, _ in table.fmi2_vrs() if var.name in OUTPUTS[self.model]]
        if self.version == 3:
            return self.s.fmu.getFloat64(self._output_vrs, nValues=self._output_count)
        return self.s.fmu.getReal(self._output_vrs)

    def time(self) -> float | None:
        if self.version == 3:
            ok, value = self.call(self.s.fmu.getFloat64, [0], nValues=1)
            return value[0] if ok else None
        return None

    def fresh_step_state(self, steps: int = 20) -> Any:
        """Reset, initialise, step ``steps`` times (inputs moving); the state handle."""
        self.s.fmu.reset()
        self.s.initialize(0.0)
        for k in range(steps):
            if self.model == "FtoObserver":
                self.s.set(q=[0.1 * k, 0.7], qd=[0.5, -0.2], tau=[1.0 + 0.01 * k, -0.5])
            self.s.do_step(k * 1e-3, 1e-3)
        return self.s.get_state()

    def base_states(self) -> list[tuple[str, Any, float]]:
        """(label, state handle, its time) of a step-mode, an initialization-mode and a terminated instance."""
        out = [("step", self.fresh_step_state(), 20e-3)]
        self.s.fmu.reset()
        if self.version == 2:
            self.s.fmu.setupExperiment(startTime=0.0)
            self.s.fmu.enterInitializationMode()
        else:
            self.s.fmu.enterInitializationMode(startTime=0.0)
        out.append(("init", self.s.get_state(), 0.0))
        self.fresh_step_state(3)
        self.s.fmu.terminate()
        out.append(("terminated", self.s.get_state(), 3e-3))
        return out

    # ------------------------------------------------------------------ one forged state
    def try_state(self, data: bytes, t: float, genuine: Any, step_mode: bool = True) -> str:
        """Deserialize, set, then use a (possibly forged) state; 'refused' or 'accepted'. The instance must
        take the genuine state back afterwards."""
        ok, st = self.call(self.s.deserialize, data)
        outcome = "refused"
        if ok:
            set_ok, _ = self.call(self.s.set_state, st)
            self.s.free_state(st)
            if set_ok:
                outcome = "accepted"
                self.read_outputs()
                now = self.time()
                for k in range(2):
                    stepped, _ = self.call(self.s.do_step, (now if now is not None else t) + k * 1e-3, 1e-3)
                    if stepped:
                        self.read_outputs()
                if not step_mode:
                    self.call(self.s.fmu.exitInitializationMode)
                    self.read_outputs()
        back, _ = self.call(self.s.set_state, genuine)
        if not back:
            raise OracleFailure("the genuine state was refused after a forged one")
        return outcome


def _mutations(data: bytes, rng: random.Random, count: int, sweep: bool):
    """(label, mutated bytes): the sweeps (if ``sweep``), then ``count`` random ones."""
    n = len(data)
    for off in range(HEADER, n - 3, 4) if sweep else ():
        buf = bytearray(data)
        struct.pack_into("<i", buf, off, 0x7FFFFFFF)
        yield f"i32@{off}=0x7fffffff", bytes(buf)
    for off in range(HEADER, n - 7, 8) if sweep else ():
        buf = bytearray(data)
        struct.pack_into("<d", buf, off, math.nan)
        yield f"f64@{off}=nan", bytes(buf)
    for _ in range(count):
        buf = bytearray(data)
        kind = rng.randrange(5)
        if kind == 0:
            off = rng.randrange(HEADER // 4, n // 4) * 4
            val = rng.choice(INT_EDGES)
            struct.pack_into("<i", buf, off, val)
            label = f"i32@{off}={val}"
        elif kind == 1:
            off = rng.randrange(HEADER // 8, n // 8) * 8
            val = rng.choice(F64_EDGES)
            struct.pack_into("<d", buf, off, val)
            label = f"f64@{off}={val}"
        elif kind == 2:
            bits = [rng.randrange(HEADER * 8, n * 8) for _ in range(rng.randint(1, 8))]
            for b in bits:
                buf[b // 8] ^= 1 << (b % 8)
            label = f"flip{bits}"
        elif kind == 3:
            off = rng.randrange(0, n - 16)
            length = rng.randint(1, 64)
            buf[off:off + length] = bytes(rng.randrange(256) for _ in range(min(length, n - off)))
            label = f"bytes@{off}+{length}"
        else:
            off = rng.randrange(HEADER // 8, n // 8) * 8
            val = struct.unpack_from("<d", buf, off)[0] * rng.choice((-1.0, 2.0, 1e10, 1e-10, 1 + 2 ** -52))
            struct.pack_into("<d", buf, off, val)
            label = f"scale@{off}"
        yield label, bytes(buf)


def run_states(host: Host, seed: int, count: int, out: dict[str, int]) -> None:
    rng = random.Random(seed)
    case = 0
    for label, state, t in host.base_states():
        data = host.s.serialize(state)
        step_mode = label == "step"
        for what, forged in _mutations(data, rng, count if step_mode else count // 4, sweep=step_mode):
            case += 1
            print(f"case {case} {label} {what}", flush=True)
            out[host.try_state(forged, t, state, step_mode)] += 1
        host.s.free_state(state)


def _hostile_value(rng: random.Random) -> float:
    return rng.choice((math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0.0, -1.0, 1e6,
                       rng.uniform(-3, 3), rng.uniform(-1e3, 1e3)))


def run_calls(host: Host, seed: int, count: int, out: dict[str, int]) -> None:
    rng = random.Random(seed)
    s = host.s
    table = s.table
    names = [v.name for v in table.variables]
    saved: list[Any] = []
    for case in range(count):
        print(f"case {case + 1} calls", flush=True)
        s.fmu.reset()
        t = 0.0
        for _ in range(rng.randint(5, 40)):
            op = rng.randrange(14)
            if op == 0:
                name = rng.choice(names)
                var = table.var(name)
                if var.type == "Float64":
                    vals = [_hostile_value(rng) if rng.random() < 0.3 else rng.uniform(0.0, 2.0)
                            for _ in range(var.size)]
                elif var.type == "Boolean":
                    vals = [rng.random() < 0.5 for _ in range(var.size)]
                else:
                    vals = [rng.choice((0, 1, 3, 7, 8, -1, 2 ** 31 - 1, 1000)) for _ in range(var.size)]
                host.call(s.set, **{name: vals})
            elif op == 1:
                host.read_outputs()
            elif op in (2, 3, 4):
                h = rng.choice((1e-3, 1e-3, 2e-3, 4e-3, 1e-12, 0.0, -1e-3, math.nan, math.inf, 1e9, 2.0 ** 70,
                                1.5e-3, 0.25, rng.uniform(0, 0.05)))
                at = t if rng.random() < 0.9 else rng.choice((t + 1.0, -t, math.nan))
                ok, _ = host.call(s.do_step, at, h)
                if ok:
                    t = at + h
            elif op == 5:
                if host.version == 2:
                    host.call(s.fmu.setupExperiment, startTime=rng.choice((0.0, 1.0, math.nan)))
                    host.call(s.fmu.enterInitializationMode)
                else:
                    host.call(s.fmu.enterInitializationMode, startTime=rng.choice((0.0, 1.0, math.nan)))
                t = 0.0
            elif op == 6:
                host.call(s.fmu.exitInitializationMode)
            elif op == 7:
                host.call(s.fmu.terminate)
            elif op == 8:
                host.call(s.fmu.reset)
                t = 0.0
            elif op == 9:
                ok, st = host.call(s.get_state)
                if ok:
                    saved.append(st)
            elif op == 10 and saved:
                st = rng.choice(saved)
                host.call(s.set_state, st)
                now = host.time()
                t = now if now is not None else t
            elif op == 11 and saved:
                ok, data = host.call(s.serialize, rng.choice(saved))
                if ok:
                    ok, st = host.call(s.deserialize, data)
                    if ok:
                        host.call(s.set_state, st)
                        s.free_state(st)
            if op == 12:  # raw sets: unknown references, wrong value counts, time
                vrs = [rng.randrange(0, len(names) + 3) for _ in range(rng.randint(1, 4))]
                vals = [_hostile_value(rng) for _ in range(rng.randint(0, 8))]
                if host.version == 3:
                    host.call(s.fmu.setFloat64, vrs, vals)
                elif len(vals) >= len(vrs):
                    host.call(s.fmu.setReal, vrs, vals[:len(vrs)])
            elif op == 13:  # raw gets: the same, with any nValues
                vrs = [rng.randrange(0, len(names) + 3) for _ in range(rng.randint(1, 4))]
                if host.version == 3:
                    host.call(s.fmu.getFloat64, vrs, nValues=rng.randint(0, 10))
                else:
                    host.call(s.fmu.getReal, vrs)
        out["sequences"] += 1
        while len(saved) > 8:
            s.free_state(saved.pop(0))
    for st in saved:
        s.free_state(st)
    host.fresh_step_state(2)  # still usable


def run_regress(host: Host, batch: dict[str, Any], out: dict[str, Any]) -> None:
    """Each case of the batch (a regression file: a field by name, an element, a value or a list of values)
    forged into a genuine step-mode state; prints ``result <name> <json>`` per case."""
    layout = batch["layout"]
    fmts = {"i32": ("<i", 4), "i64": ("<q", 8), "u64": ("<Q", 8), "f64": ("<d", 8)}
    state = host.fresh_step_state()
    genuine = host.s.serialize(state)
    if len(genuine) != layout["size"]:
        raise OracleFailure(f"the layout is of another build ({layout['size']} bytes, the state has {len(genuine)})")
    for n, case in enumerate(batch["cases"], 1):
        offset, kind, count = layout["fields"][case["field"]]
        fmt, size = fmts[kind]
        values = case["values"] if "values" in case else [case["value"]]
        elem = int(case.get("element", 0))
        if not 0 <= elem <= count - len(values):
            raise OracleFailure(f"{case['field']} has {count} elements, {len(values)} from {elem} asked for")
        data = bytearray(genuine)
        for k, value in enumerate(values):
            struct.pack_into(fmt, data, offset + (elem + k) * size, float(value) if kind == "f64" else int(value))
        print(f"case {n} {case['name']}: {case['field']}[{elem}:] = {values} at offset {offset + elem * size}",
              flush=True)
        before = len(host.s.errors())
        result = host.try_state(bytes(data), 20e-3, state)
        messages = [m for m in host.s.errors()[before:] if "forged or corrupt state" in m]
        ok, _ = host.call(host.s.do_step, 20e-3, 1e-3)  # the instance goes on from its genuine state
        host.read_outputs()
        host.call(host.s.set_state, state)
        print("result " + json.dumps({"name": case["name"], "outcome": result, "messages": messages,
                                      "usable": ok}), flush=True)
        out[result] += 1


def run_mode(mode: str, model: str, version: int, seed: int, count: int, fmu_dir: str,
             extra: str | None = None) -> dict[str, int]:
    """One mode on a fresh instance; its summary (refused / accepted states, sequences, calls, failed calls).
    Raises :class:`OracleFailure`."""
    host = Host(model, version, fmu_dir)
    out: dict[str, int] = {"refused": 0, "accepted": 0, "sequences": 0}
    if mode == "states":
        run_states(host, seed, count, out)
    elif mode == "calls":
        run_calls(host, seed, count, out)
    else:
        assert extra is not None, "regress needs the batch file"
        run_regress(host, json.loads(Path(extra).read_text()), out)
    out["calls"] = host.calls
    out["failed_calls"] = host.failed_calls
    host.s.fmu.freeInstance()
    return out


def main(argv: list[str]) -> int:
    mode, model, version, seed, count, fmu_dir = argv[:6]
    try:
        if mode == "campaign":  # states, then calls on a fresh instance: one process (start-up, imports)
            states = run_mode("states", model, int(version), int(seed), int(count), fmu_dir)
            print("summary states " + json.dumps(states), flush=True)
            calls = run_mode("calls", model, int(version), int(argv[6]), int(argv[7]), fmu_dir)
            print("summary calls " + json.dumps(calls), flush=True)
            return 0
        out = run_mode(mode, model, int(version), int(seed), int(count), fmu_dir, argv[6] if len(argv) > 6 else None)
    except OracleFailure as exc:
        print(f"FAIL {exc}", flush=True)
        return 3
    print("summary " + json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
