"""The public Udacity-simulator recordings that bidil-drive trains on: eight drivers' recordings of
the lake track and three of the jungle track (../shared/data/public-recordings.tsv).

From public GitHub repositories, pinned by commit: 41,578 lake rows and 15,129 jungle rows with
centre, left and right cameras, recorded with the real simulator. They are not part of this
repository (about 2 GB). Put each one's folder under one root, as
``ROOT/<owner>+<name>/<folder>`` (``git archive COMMIT FOLDER | tar -x -C ROOT/<owner>+<name>``),
and point ``BIDIL_PUBLIC_DATA`` at ROOT (default: ``../data/public`` beside the checkout).
Other public recordings are kept for independent evaluation: train and select on these only.

    python -m recordings.logs.public [ROOT]      lists what is found and how many rows each has
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class PublicRecording:
    repo: str      # owner/name on GitHub
    commit: str
    folder: str    # inside the repository ("" for its root)
    rows: int
    note: str = ""

    @property
    def name(self) -> str:
        return self.repo.replace("/", "+")

    def path(self, root: Path) -> Path:
        return root / self.name / self.folder if self.folder else root / self.name


PUBLIC_RECORDINGS = (
    PublicRecording("2002Esala/Track2", "8a38a4e3f6ebfe4eba11e55260f611be7f6cd2f0", "", 5113),
    PublicRecording("AdiJoost/Track_one", "f6c93b6074c8c0536e4994707e589886adc9507f", "", 5659),
    PublicRecording("AkbariBengar/Data_AutonomousCar", "69ec8a175b0ee1770c5e0deb528fcd6bb0fc8e14", "", 1731),
    PublicRecording("Chengal14/Track", "628d83aaf98f5b4ad08c539455fa85a67dd5f3db", "track", 5132),
    PublicRecording("naicu09tudor/Track", "201403db88d819814c1a3e9496ae8c0b6be4bf9f", "Data", 5409, "macOS paths"),
    PublicRecording("Yeok-c/DNN_Self_Driving_Course", "e25f9067f4ae366b5facebf136ac6fbcbfbf6070", "track", 7298),
    PublicRecording("AVSSravan/Track", "ec990b7936a357acacf5353595f4435e9de203f4", "", 6471),
    PublicRecording("Chabachib/self-driving-car-project", "96452fbd66d78aaa3cd255648b51fe3c35a25589", "data", 4765,
                    "', ' between paths and ',' between numbers; two sessions in one file"),
)


JUNGLE_RECORDINGS = (
    PublicRecording("rmunoz78/Self_Driving_Car_Data", "929e57519c48c19d88ee36543f71047c3d819413", "Track_2", 4805,
                    "analogue steering"),
    PublicRecording("7558422012/track3", "0bb6ff0ee22ed94ffa9ce4ec4e6954456908049c", "", 3213,
                    "keyboard steering, some recovery from the cliffs"),
    PublicRecording("nicholas-necyk/self-driving-car-project", "9b1225b533e56ed0e2854924d1c417d9ab3fddad", "track2", 7111,
                    "keyboard steering; bare file names; a slow driver (12.7 mph); listed since 2026-12-23: no "
                    "shipped model trained on it"),
)
TRACKS = {"lake": PUBLIC_RECORDINGS, "jungle": JUNGLE_RECORDINGS}


def public_root() -> Path:
    default = Path(__file__).resolve().parents[2].parent / "data" / "public"
    return Path(os.environ.get("BIDIL_PUBLIC_DATA", default))


def shared_lake_logs() -> list[Path]:
    """The two shared lake recordings beside the checkout (../shared/data/udacity), present or not:
    with the public recordings, the training data of the shipped models."""
    shared = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "udacity"
    return [shared / "lake_curves", shared / "lake_recover"]


def found(root: Path | None = None, recordings=PUBLIC_RECORDINGS) -> list[tuple[PublicRecording, Path]]:
    """The `recordings` (default: the lake ones) present under root, each as its folder holding
    driving_log.csv."""
    root = root or public_root()
    return [(r, r.path(root)) for r in recordings if (r.path(root) / "driving_log.csv").is_file()]


def training_recordings() -> dict[str, tuple[Path, str]]:
    """name -> (folder, track) of every training recording found: the shared lake logs and the
    public lake and jungle recordings (the shipped default's data)."""
    out = {f"shared+{p.name}": (p, "lake") for p in shared_lake_logs() if (p / "driving_log.csv").is_file()}
    out.update({r.name: (p, "lake") for r, p in found(recordings=PUBLIC_RECORDINGS)})
    out.update({r.name: (p, "jungle") for r, p in found(recordings=JUNGLE_RECORDINGS)})
    return out


def track_share_weights(logs: list[tuple[str, str]], track: str, share: float) -> dict[str, float]:
    """bidil-train --log-weight values (log -> weight) that give the recordings of `track` a
    `share` (0 < share < 1) of the training draws, by rows: `logs` are (path, track) pairs."""
    from recordings.logs.driving_log import read_driving_log

    if not 0 < share < 1:
        raise ValueError(f"a track's share must be in (0, 1), not {share}")
    rows = {str(p): len(read_driving_log(p)) for p, _ in logs}
    on = [str(p) for p, t in logs if t == track]
    if not on or len(on) == len(logs):
        raise ValueError(f"a share of {track!r} needs recordings on it and off it")
    rows_on = sum(rows[p] for p in on)
    weight = share / (1 - share) * (sum(rows.values()) - rows_on) / rows_on
    return {p: weight for p in on}


def main(argv=None) -> None:
    from recordings.logs.driving_log import read_driving_log

    args = sys.argv[1:] if argv is None else argv
    root = Path(args[0]) if args else public_root()
    present = dict((r.repo, p) for r, p in found(root, PUBLIC_RECORDINGS + JUNGLE_RECORDINGS))
    for r in PUBLIC_RECORDINGS + JUNGLE_RECORDINGS:
        if r.repo in present:
            log = read_driving_log(present[r.repo])
            print(f"{r.repo}@{r.commit[:7]} {r.folder or '.'}: {len(log)} rows read ({r.rows} expected)")
        else:
            print(f"{r.repo}@{r.commit[:7]} {r.folder or '.'}: not under {root}")


if __name__ == "__main__":
    main()
