"""bidil-sim's world: a synthetic track (recordings.worlds.synthetic.track) seen through the headless renderer
(recordings.worlds.synthetic.render), with a kinematic bicycle car (recordings.worlds.car), and the pure-pursuit expert
that drives it for recordings.

The world advances one frame period (1/15 s of simulated time) per step, in fixed physics steps,
with the steering and throttle that come back. Measured: laps completed, time off the road, mean
and max cross-track error, mean speed. A drive ends after its laps, its simulated time, or 5 s
off the road (or 4 road half-widths out).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import datetime, timedelta

import numpy as np

from recordings.driver import Observation, drive, encode_jpeg
from recordings.logs.path import MPH, pursuit_curvature, steering_for
from recordings.worlds.car import Car
from recordings.worlds.synthetic.render import render
from recordings.worlds.synthetic.track import Track

FRAME_HZ = 15.0


def pure_pursuit(track: Track, car: Car, index: int, lookahead_m: float = 8.0, offset_m: float = 0.0) -> float:
    """The expert's normalised steering towards the centre line (shifted `offset_m` to the left)."""
    j = (index + int(lookahead_m / 0.5)) % len(track.centre)
    h = float(track.heading(j))
    tx = track.centre[j, 0] - offset_m * math.sin(h)
    ty = track.centre[j, 1] + offset_m * math.cos(h)
    return max(-1.0, min(1.0, float(steering_for(pursuit_curvature((tx - car.x, ty - car.y), heading_rad=car.yaw)))))


@dataclass
class DriveReport:
    track: str
    weather: str
    frames: int = 0
    laps: float = 0.0
    sim_time_s: float = 0.0
    off_road_s: float = 0.0
    cross_track: list[float] = field(default_factory=list)
    speeds: list[float] = field(default_factory=list)
    path: list[tuple[float, float]] = field(default_factory=list)

    def summary(self) -> dict:
        xte = np.abs(self.cross_track) if self.cross_track else np.zeros(1)
        return {"track": self.track, "weather": self.weather, "frames": self.frames,
                "laps_completed": int(self.laps + 1e-9), "distance_laps": round(self.laps, 3),
                "sim_time_s": round(self.sim_time_s, 2), "time_off_road_s": round(self.off_road_s, 2),
                "mean_cross_track_m": round(float(xte.mean()), 3), "max_cross_track_m": round(float(xte.max()), 3),
                "mean_speed_mph": round(float(np.mean(self.speeds)) if self.speeds else 0.0, 2)}


class TrackWorld:
    """One drive on a track from its start line: `laps` laps, at most `max_sim_s` simulated s.

    recorder: a DrivingLogWriter for the three cameras; its rows are stamped with simulated time,
    counted from `clock_start` (deterministic logs) or else from the wall clock at the start.
    """

    def __init__(self, track: Track, weather: str, laps: float, max_sim_s: float = 600.0, recorder=None,
                 seed: int = 0, start_speed_mph: float = 0.0, clock_start: datetime | None = None) -> None:
        self.track, self.weather, self.laps, self.max_sim_s = track, weather, laps, max_sim_s
        self.recorder, self.clock_start = recorder, clock_start or datetime.now().replace(microsecond=0)
        self.rng = np.random.default_rng(seed)
        self.car = Car(*track.centre[0], float(track.heading(0)), start_speed_mph * MPH)
        self.rep = DriveReport(track.name, weather)
        self.index, self.travelled, self.last_s, self.lateral = 0, 0.0, 0.0, 0.0
        self.off_streak, self.left_road, self._jpeg = 0.0, False, b""

    @property
    def sim_time_s(self) -> float:
        return self.rep.sim_time_s

    def done(self) -> bool:
        return (self.left_road or self.travelled >= self.laps * self.track.length_m
                or self.rep.sim_time_s >= self.max_sim_s)

    def observe(self) -> Observation:
        car, track = self.car, self.track
        self.index, s, self.lateral = track.frame_of(car.x, car.y, self.index)
        delta_s = (s - self.last_s + track.length_m / 2) % track.length_m - track.length_m / 2
        self.travelled += delta_s if self.rep.frames else 0.0
        self.last_s = s
        frame = render(track, car.x, car.y, car.yaw, self.weather, index_hint=self.index, rng=self.rng)
        self._jpeg = encode_jpeg(frame)
        return Observation(self._jpeg, car.steering_deg, 0.0, car.speed_mph, {"car": car, "index": self.index})

    def advance(self, steering: float, throttle: float) -> None:
        car, rep, track = self.car, self.rep, self.track
        if self.recorder is not None:
            sides = [encode_jpeg(render(track, car.x, car.y, car.yaw, self.weather, cam, self.index, self.rng))
                     for cam in ("left", "right")]
            when = self.clock_start + timedelta(seconds=rep.frames / FRAME_HZ)
            self.recorder.write(self._jpeg, steering, max(0.0, throttle), car.speed_mph,
                                brake=max(0.0, -throttle), when=when, left=sides[0], right=sides[1])
        car.step(steering, throttle, 1.0 / FRAME_HZ)
        rep.frames += 1
        rep.sim_time_s += 1.0 / FRAME_HZ
        rep.cross_track.append(self.lateral)
        rep.speeds.append(car.speed_mph)
        rep.path.append((car.x, car.y))
        if abs(self.lateral) > track.half_width_m:
            rep.off_road_s += 1.0 / FRAME_HZ
            self.off_streak += 1.0 / FRAME_HZ
            if self.off_streak > 5.0 or abs(self.lateral) > 4 * track.half_width_m:
                self.left_road = True  # left the road for good
        else:
            self.off_streak = 0.0
        rep.laps = self.travelled / track.length_m


def drive_track(track: Track, weather: str, laps: float, control, max_sim_s: float = 600.0, realtime: bool = False,
                recorder=None, seed: int = 0, start_speed_mph: float = 0.0,
                clock_start: datetime | None = None) -> DriveReport:
    """Drive `laps` laps from the start line with control(Observation) -> (steering, throttle)."""
    world = TrackWorld(track, weather, laps, max_sim_s, recorder, seed, start_speed_mph, clock_start)
    return drive(world, control, realtime).rep


def expert_control(track: Track, set_speed_mph: float = 12.0, seed: int = 0):
    """Pure pursuit with recovery manoeuvres: every few seconds the target line moves up to 2.5 m
    to one side for a moment, so the log holds drifts away from the centre and the way back."""
    rng = np.random.default_rng(seed)
    state = {"offset": 0.0, "until": 0, "frame": 0}

    def control(obs: Observation) -> tuple[float, float]:
        car, index = obs.info["car"], obs.info["index"]
        state["frame"] += 1
        if state["frame"] >= state["until"]:
            drifting = state["offset"] == 0.0 and rng.random() < 0.5
            state["offset"] = float(rng.uniform(-2.5, 2.5)) if drifting else 0.0
            state["until"] = state["frame"] + int(rng.integers(15, 45))
        steering = pure_pursuit(track, car, index, offset_m=state["offset"])
        throttle = max(-1.0, min(1.0, 0.3 * (set_speed_mph - car.speed_mph)))
        return steering, throttle

    return control
