#!/usr/bin/env python3
"""Zip the add-on into a file that Blender installs (Edit > Preferences > Add-ons >
Install...): the package's Python files under a top folder ``rayfile_blender/``.

    python3 blender/build_addon.py [-o rayfile_blender-0.1.0.zip]
"""

import argparse
import ast
import os
import zipfile

HERE = os.path.dirname(os.path.abspath(__file__))
PACKAGE = os.path.join(HERE, "rayfile_blender")


def version():
    """The add-on's version, read from bl_info without importing bpy."""
    with open(os.path.join(PACKAGE, "__init__.py"), encoding="utf-8") as f:
        tree = ast.parse(f.read())
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", None) == "bl_info":
            return ".".join(str(v) for v in ast.literal_eval(node.value)["version"])
    raise SystemExit("no bl_info in rayfile_blender/__init__.py")


def build(out):
    names = sorted(n for n in os.listdir(PACKAGE) if n.endswith(".py"))
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for name in names:
            z.write(os.path.join(PACKAGE, name), f"rayfile_blender/{name}")
    return names


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-o", "--output", default=f"rayfile_blender-{version()}.zip")
    args = p.parse_args()
    names = build(args.output)
    print(f"wrote {args.output}: {len(names)} files")


if __name__ == "__main__":
    main()
