#!/usr/bin/env python3
"""Regenerates the assets into a temporary folder and checks that they equal the committed files.

Fails (exit 1, naming the files) when a mesh or objects.json was edited by hand or the generator
changed without the outputs being regenerated and committed.
"""
import filecmp
import pathlib
import subprocess
import sys
import tempfile


def main() -> int:
    assets = pathlib.Path(sys.argv[1]).resolve()
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, str(assets / "tools" / "generate_meshes.py"), "--out", tmp],
                       check=True, stdout=subprocess.DEVNULL)
        generated = sorted(p.relative_to(tmp) for p in pathlib.Path(tmp).rglob("*") if p.is_file())
        if not generated:
            print("FAIL: the generator wrote nothing")
            return 1
        differ = [str(rel) for rel in generated
                  if not (assets / rel).is_file() or not filecmp.cmp(assets / rel, pathlib.Path(tmp) / rel, shallow=False)]
    if differ:
        print("FAIL: committed assets differ from a fresh generation: " + ", ".join(differ))
        print("      run: python3 assets/tools/generate_meshes.py, and commit the result")
        return 1
    print(f"PASS: {len(generated)} generated files match the committed assets")
    return 0


if __name__ == "__main__":
    sys.exit(main())
