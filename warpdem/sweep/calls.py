"""The record of each `warpdem sweep` call that ran points: where they ran and how fast.

One JSON line per call in DIR/calls.jsonl (appended, never rewritten):

    {"start": "2026-12-17T18:00:00Z", "wall": 612.3, "host": ..., "workers": 8,
     "devices": ["cuda:0 (NVIDIA H100 80GB HBM3) [CUDA_VISIBLE_DEVICES=0]", ...],
     "points": [{"name", "state", "device", "wall", "particle_steps", "rate", "turns"}, ...],
     "particle_steps": ..., "aggregate_rate": ..., "mean_point_rate": ..., "gpus_busy": ...}

A point's `particle_steps` are those its run launched in this call (the output's
attempt_particle_steps: each simulation's particle count times its steps, warpdem.stirring.
runner), `rate` = particle_steps / its run's wall time [particle-steps/s], `turns` the
stirrer's angle its time series reached [turn]. The call's `aggregate_rate` is the sum of the
points' particle_steps over the call's wall time; `gpus_busy` = aggregate_rate /
mean_point_rate, the number of workers the sweep kept busy at one run's speed (the scaling of
the sweep over a machine's GPUs: 8 on eight GPUs fully used).
"""

from __future__ import annotations

import json
import os
import time

CALLS = "calls.jsonl"


def attempt(path: str, since: float = 0.0) -> dict:
    """What the last run of output `path` did: particle_steps (its attempt_particle_steps), turns
    (the last `turns` of its time series [turn]), turns_total (its scenario's stirrer.turns),
    time (the last `time` of its time series [s]), stage (the stage it was in) and device (its
    `device` attribute); zeros and "" where the file or the values are missing, or the file is
    older than `since` (epoch s: a run that stopped before writing leaves the counts of the
    attempt before it)."""
    got = {"particle_steps": 0, "turns": 0.0, "turns_total": 0.0, "time": 0.0, "stage": "", "device": ""}
    if not os.path.exists(path) or os.path.getmtime(path) < since:
        return got
    try:
        import h5py  # noqa: PLC0415

        with h5py.File(path, "r", locking=False) as h:
            got["particle_steps"] = int(h.attrs.get("attempt_particle_steps", 0))
            for key in ("device", "stage"):
                val = h.attrs.get(key, "")
                got[key] = val.decode() if isinstance(val, bytes) else str(val)
            for key in ("turns", "time"):
                col = h.get(f"timeseries/{key}")
                if col is not None and col.shape[0]:
                    got[key] = float(col[-1])
            got["turns_total"] = float(json.loads(h.attrs.get("scenario", "{}")).get("stirrer", {}).get("turns", 0.0))
    except Exception:  # noqa: BLE001  (a file a killed run left half-written: nothing to count)
        pass
    return got


def summarise(results: list[dict], wall: float, start: float, host: str, workers: int) -> dict:
    """The call's record from the results of its points that ran (run_point's dicts with the
    `attempt` keys); `wall` [s] from the first submission to the last result, `start` (epoch s)."""
    points = []
    for r in (r for r in results if not r.get("skipped")):
        ps = int(r.get("particle_steps", 0))
        device = r.get("gpu") or r.get("device") or ""
        if device and r.get("visible_devices"):  # a local worker's GPU: every one is its cuda:0
            device += f" [CUDA_VISIBLE_DEVICES={r['visible_devices']}]"
        points.append(
            {
                "name": r["name"],
                "state": r["state"],
                "device": device,
                "wall": float(r.get("wall", 0.0)),
                "particle_steps": ps,
                "rate": ps / r["wall"] if r.get("wall") else 0.0,
                "turns": round(float(r.get("turns", 0.0)), 4),
            }
        )
    total = sum(p["particle_steps"] for p in points)
    rates = [p["rate"] for p in points if p["rate"] > 0]
    aggregate = total / wall if wall > 0 else 0.0
    mean_rate = sum(rates) / len(rates) if rates else 0.0
    return {
        "start": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(start)),
        "wall": wall,
        "host": host,
        "workers": workers,
        "devices": sorted({p["device"] for p in points if p["device"]}),
        "points": points,
        "particle_steps": total,
        "aggregate_rate": aggregate,
        "mean_point_rate": mean_rate,
        "gpus_busy": aggregate / mean_rate if mean_rate > 0 else 0.0,
    }


def append(out_dir: str, record: dict) -> str:
    """Append `record` as one line of DIR/calls.jsonl; its path."""
    path = os.path.join(out_dir, CALLS)
    with open(path, "a") as fh:
        fh.write(json.dumps(record) + "\n")
    return path


def line(record: dict) -> str:
    """One log line of a call's record."""
    return (
        f"sweep: this call ran {len(record['points'])} points on {record['workers']} workers in {record['wall']:.0f} s: "
        f"{record['particle_steps']:.3e} particle-steps, aggregate {record['aggregate_rate']:.3e} particle-steps/s, "
        f"{record['mean_point_rate']:.3e} per run ({record['gpus_busy']:.2f} workers busy)"
    )
