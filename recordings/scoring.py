"""Closed-loop scores of a model over recorded worlds: each log driven through one bidil-drive
told the simulated frame period, and the runs pooled as NVIDIA pools them (interventions and
elapsed time summed). The autonomy table, DAgger's rounds and the closed-loop
leave-one-driver-out experiment score with these."""

from __future__ import annotations

from pathlib import Path

from recordings.worlds.recorded.world import INTERVENTION_S


def by_frame_period(model: Path, worlds: list):
    """Yield (world, server) for each recorded world in `worlds`, through one bidil-drive serving
    `model` per frame period, told that simulated period (--fixed-dt), as a stateful model must be;
    worlds with irregular frames (gaps) share one server that reads the simulated clock from the
    telemetry (--sim-clock)."""
    from recordings.replay import drive_server

    def clock(world) -> tuple[str, ...]:
        return ("--sim-clock",) if world.gaps is not None else ("--fixed-dt", f"{1 / round(world.fps, 3):.6f}")

    for args in sorted({clock(w) for w in worlds}, reverse=True):  # irregular first, then the rates ascending
        with drive_server([str(model), *args, "--threads", "1"]) as server:
            for world in worlds:
                if clock(world) == args:
                    yield world, server


def log_worlds(logs: list[Path], part: str, frames: int | None, speed_modes=("server", "recorded"),
               val_frac: float = 0.2, track: str = "lake", **world_kw) -> list:
    """The recorded world of each log at each speed mode (`track`'s road, or world_kw's road;
    part: val, the held-out last val_frac of the rows, or all; world_kw: RecordedWorld's fps,
    gaps, perturbation, seed, road)."""
    from recordings.replay import recorded_world
    from recordings.worlds.recorded.road import ROADS

    road = world_kw.pop("road", None) or ROADS[track]
    return [recorded_world(log, frames, val_frac if part == "val" else None, speed_mode=m, road=road,
                           **world_kw) for m in speed_modes for log in logs]


def drive_logs(model: Path, logs: list[Path], part: str, frames: int | None, speed_modes=("server", "recorded"),
               val_frac: float = 0.2, track: str = "lake", **world_kw) -> dict[str, list[dict]]:
    """speed mode -> the summaries of `model` driving each log's recorded world (log_worlds)."""
    from recordings.replay import closed_loop_replay

    out: dict[str, list[dict]] = {m: [] for m in speed_modes}
    worlds = log_worlds(logs, part, frames, speed_modes, val_frac, track, **world_kw)
    for world, server in by_frame_period(model, worlds):
        world, _ = closed_loop_replay(world, server.url, progress=False)
        out[world.speed_mode].append(world.summary())
    return out


def expert_logs(logs: list[Path], part: str, frames: int | None, speed_modes=("server", "recorded"),
                val_frac: float = 0.2, track: str = "lake", return_s: float | None = None,
                smooth_s: float = 0.0, **world_kw) -> dict[str, list[dict]]:
    """drive_logs for the recorded path's expert (recordings.expert, aiming return_s seconds
    ahead, the human's steering smoothed over smooth_s): with smooth_s=0 the world's ceiling
    (the human's line), with 1.5 s what a model that learned DAgger's labels scores."""
    from recordings.expert import expert_drive

    out: dict[str, list[dict]] = {m: [] for m in speed_modes}
    for world in log_worlds(logs, part, frames, speed_modes, val_frac, track, **world_kw):
        out[world.speed_mode].append(expert_drive(world, return_s=return_s, smooth_s=smooth_s).summary())
    return out


def pooled(runs: list[dict]) -> dict:
    n = sum(r["interventions"] for r in runs)
    n_path = sum(r["interventions_path"] for r in runs)
    elapsed = sum(r["elapsed_s"] for r in runs)
    frames = sum(r["frames"] for r in runs)
    return {"autonomy_pct": round((1 - n * INTERVENTION_S / elapsed) * 100, 1), "interventions": n,
            "interventions_path": n_path, "elapsed_s": round(elapsed, 1), "frames": frames,
            "mean_abs_centre_offset_m": round(sum(r["mean_abs_centre_offset_m"] * r["frames"] for r in runs) / frames, 2),
            "mean_speed_mph": round(sum(r["mean_speed_mph"] * r["frames"] for r in runs) / frames, 1),
            "steering_change_per_s": round(sum(r["steering_change_per_s"] * r["elapsed_s"] for r in runs) / elapsed, 3),
            "sign_flip_pct": round(sum(r["sign_flip_pct"] * r["frames"] for r in runs) / frames, 2)}
