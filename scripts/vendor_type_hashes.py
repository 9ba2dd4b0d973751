"""The vendored interface definitions (vendor/moveit_msgs, vendor/object_recognition_msgs)
against their upstream text: checksums and RIHS01 type hashes.

    # record, from git clones of the upstream repositories (reads the files at the
    # commits named below, not the vendored copies), into vendor/UPSTREAM.json:
    python scripts/vendor_type_hashes.py record \
        --repo moveit_msgs=/path/to/moveit_msgs --repo object_recognition_msgs=/path/to/orm

    # the hashes rosidl computes from the vendored files (what the test compares):
    python scripts/vendor_type_hashes.py show

A type hash is computed as rosidl does at build time: rosidl_adapter turns each .msg/.srv
into .idl, and rosidl_generator_type_description hashes the full type description, reading
the descriptions of the other packages' types (std_msgs, geometry_msgs, ...) from their
installed share/ folders. Needs the venv's rosidl and message wheels; no ROS node is run.
"""
from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VENDOR = ROOT / "vendor"
RECORD = VENDOR / "UPSTREAM.json"

# What is vendored, and from where. The file lists are the (19) set, closed under
# the types they name.
SOURCES = {
    "object_recognition_msgs": {
        "repository": "https://github.com/wg-perception/object_recognition_msgs",
        "ref": "ros2",
        "commit": "c31772fc3f21af8efb087536f6925f354ddb69a3",
        "files": ["msg/ObjectType.msg"],
    },
    "moveit_msgs": {
        "repository": "https://github.com/moveit/moveit_msgs",
        "ref": "2.6.0",
        "commit": "55f802fe3ac455123efcdba1037d3abf2c8e4dcb",
        "files": [
            "msg/AttachedCollisionObject.msg", "msg/BoundingVolume.msg",
            "msg/CollisionObject.msg", "msg/Constraints.msg", "msg/JointConstraint.msg",
            "msg/MoveItErrorCodes.msg", "msg/OrientationConstraint.msg",
            "msg/PositionConstraint.msg", "msg/PositionIKRequest.msg", "msg/RobotState.msg",
            "msg/VisibilityConstraint.msg", "srv/GetPositionFK.srv", "srv/GetPositionIK.srv",
        ],
    },
}
# Build order: moveit_msgs names object_recognition_msgs/ObjectType.
PACKAGES = ("object_recognition_msgs", "moveit_msgs")


def git_blob_id(data: bytes) -> str:
    """The object id git gives a file with these bytes (``git hash-object``): what
    ``git ls-tree <commit>`` of the upstream repository lists for it."""
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


def checksums(data: bytes) -> dict:
    return {"git_blob": git_blob_id(data), "sha256": hashlib.sha256(data).hexdigest()}


def _share_dir(package: str) -> Path:
    """The package's installed share/ folder: through the ament index when one is set up
    (a ROS install), else in this interpreter's prefix (a venv of the PyPI wheels)."""
    import os
    if os.environ.get("AMENT_PREFIX_PATH"):
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(package))
    return Path(sys.prefix) / "share" / package


def type_hashes(texts: dict[str, dict[str, bytes]]) -> dict[str, str]:
    """RIHS01 hashes of every type in ``texts`` ({package: {"msg/X.msg": bytes}}), and of
    each service's Request, Response and Event, as rosidl computes them at build time.
    Packages are processed in PACKAGES order, so one may name the types of an earlier
    one; other packages' descriptions come from their installed share/ folders."""
    from rosidl_adapter.msg import convert_msg_to_idl
    from rosidl_adapter.srv import convert_srv_to_idl
    from rosidl_generator_type_description import generate_type_hash

    hashes: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="vendor-hashes-") as tmp:
        tmp = Path(tmp)
        generated: dict[str, Path] = {}   # package -> folder of its generated .json
        for package in [p for p in PACKAGES if p in texts] + \
                [p for p in texts if p not in PACKAGES]:
            src, idl, out = tmp / "src" / package, tmp / "idl" / package, tmp / "out" / package
            tuples = []
            for rel, data in sorted(texts[package].items()):
                path = src / rel
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
                rel = Path(rel)
                (idl / rel.parent).mkdir(parents=True, exist_ok=True)
                convert = convert_msg_to_idl if rel.suffix == ".msg" else convert_srv_to_idl
                with contextlib.redirect_stdout(io.StringIO()):   # it prints every file
                    convert(src, package, rel, idl / rel.parent)
                tuples.append(f"{idl}:{rel.with_suffix('.idl').as_posix()}")
            includes = []
            for dep in _dependencies(texts[package]):
                if dep == package:
                    continue
                includes.append(f"{dep}:{generated[dep] if dep in generated else _share_dir(dep)}")
            args = tmp / f"{package}.json"
            args.write_text(json.dumps({"package_name": package, "output_dir": str(out),
                                        "idl_tuples": tuples, "include_paths": includes}))
            for path in generate_type_hash(str(args)):
                content = json.loads(Path(path).read_text())
                for entry in content["type_hashes"]:
                    if entry["type_name"].startswith(f"{package}/"):
                        hashes[entry["type_name"]] = entry["hash_string"]
            generated[package] = out
    return dict(sorted(hashes.items()))


def _dependencies(files: dict[str, bytes]) -> set[str]:
    """The packages whose types the definitions name (``pkg/Type`` field types), plus
    builtin_interfaces and service_msgs, which every service's Event message uses."""
    deps = set()
    for rel, data in files.items():
        for line in data.decode().splitlines():
            words = line.split("#", 1)[0].split()
            if len(words) >= 2 and "/" in words[0] and "=" not in words[1]:
                deps.add(words[0].split("/", 1)[0])
        if rel.endswith(".srv"):
            deps |= {"builtin_interfaces", "service_msgs"}
    return deps


def vendored_texts() -> dict[str, dict[str, bytes]]:
    return {package: {rel: (VENDOR / package / rel).read_bytes()
                      for rel in SOURCES[package]["files"]} for package in PACKAGES}


def upstream_texts(repos: dict[str, str]) -> dict[str, dict[str, bytes]]:
    """The files at the recorded commits, read with git from clones of upstream."""
    texts = {}
    for package in PACKAGES:
        source = SOURCES[package]
        repo = repos[package]
        commit = subprocess.run(["git", "-C", repo, "rev-parse", f"{source['ref']}^{{commit}}"],
                                check=True, capture_output=True, text=True).stdout.strip()
        if commit != source["commit"]:
            sys.exit(f"{package}: {source['ref']} is {commit} in {repo}, "
                     f"expected {source['commit']}")
        texts[package] = {rel: subprocess.run(["git", "-C", repo, "show", f"{commit}:{rel}"],
                                              check=True, capture_output=True).stdout
                          for rel in source["files"]}
    return texts


def record(repos: dict[str, str]) -> dict:
    texts = upstream_texts(repos)
    return {
        "how": "python scripts/vendor_type_hashes.py record --repo moveit_msgs=<clone> "
               "--repo object_recognition_msgs=<clone>: the files read with git at the "
               "commits below, hashed by rosidl_adapter + rosidl_generator_type_description "
               "(ROS 2 Jazzy wheels) in a temporary folder",
        "packages": {package: {"repository": SOURCES[package]["repository"],
                               "ref": SOURCES[package]["ref"],
                               "commit": SOURCES[package]["commit"],
                               "files": {rel: checksums(data)
                                         for rel, data in texts[package].items()}}
                     for package in PACKAGES},
        "type_hashes": type_hashes(texts),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record", help="record checksums and hashes from upstream clones")
    rec.add_argument("--repo", action="append", default=[], metavar="PACKAGE=PATH",
                     help="a git clone of a package's upstream repository")
    rec.add_argument("--output", type=Path, default=RECORD)
    sub.add_parser("show", help="the hashes of the vendored files")
    args = parser.parse_args(argv)
    if args.command == "show":
        print(json.dumps(type_hashes(vendored_texts()), indent=2))
        return 0
    repos = dict(r.split("=", 1) for r in args.repo)
    missing = [p for p in PACKAGES if p not in repos]
    if missing:
        parser.error(f"--repo missing for {', '.join(missing)}")
    args.output.write_text(json.dumps(record(repos), indent=2) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
