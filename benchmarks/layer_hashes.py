"""Per-job sha256 of every layer's decoded pixels: the check that a refactor left the layer
images unchanged. Builds each example and each job in benchmarks/identity-jobs/ with the
dlpprep of the tree given (``--no-check``, two workers) into a temporary folder, and prints
``{job: "N layers <hash>"}`` as JSON. Run it on two commits and diff the outputs:

    python benchmarks/layer_hashes.py /path/to/old/checkout > old.json
    python benchmarks/layer_hashes.py . > new.json && diff old.json new.json

The job files are read from this checkout (so both trees build the same jobs); a job the old
tree refuses prints ``FAILED`` and its error line.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
from PIL import Image

HERE = Path(__file__).resolve().parent


def layer_hash(archive: Path) -> str:
    """ "N layers <first 16 hex of sha256 over the decoded layer arrays, in layer order>"."""
    h = hashlib.sha256()
    with zipfile.ZipFile(archive) as z:
        names = sorted((n for n in z.namelist() if n[:-4].isdigit()), key=lambda n: int(n[:-4]))
        for n in names:
            h.update(np.asarray(Image.open(io.BytesIO(z.read(n)))).tobytes())
    return f"{len(names)} layers {h.hexdigest()[:16]}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tree", type=Path, help="the checkout whose dlpprep builds the jobs")
    args = ap.parse_args()
    jobs = sorted((HERE.parent / "examples").glob("*.yaml"))
    jobs += sorted((HERE / "identity-jobs").glob("*.yaml"))
    env = {**os.environ, "PYTHONPATH": str(args.tree.resolve())}
    out = {}
    with tempfile.TemporaryDirectory() as td:
        for job in jobs:
            target = Path(td) / f"{job.stem}.zip"
            cmd = [sys.executable, "-m", "dlpprep", "build", str(job), "-o", str(target)]
            r = subprocess.run(  # in the temporary folder: the cwd would shadow PYTHONPATH
                [*cmd, "-q", "--no-check", "-j", "2"],
                capture_output=True,
                text=True,
                env=env,
                cwd=td,
            )
            if r.returncode != 0:
                out[job.stem] = "FAILED " + (r.stderr.strip().splitlines() or ["?"])[-1]
                continue
            out[job.stem] = layer_hash(target)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
