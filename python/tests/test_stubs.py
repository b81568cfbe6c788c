"""The type stubs say what the module has: every name, every argument with its
default, and the docstrings help() shows."""

import ast
import inspect
import pathlib

import pytest
import rayfile

STUB = pathlib.Path(rayfile.__file__).with_name("_rayfile.pyi")


def stub_tree():
    return ast.parse(STUB.read_text())


def defined(body):
    """The names a module or class body of the stub defines, with their nodes."""
    out = {}
    for node in body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            out.setdefault(node.name, []).append(node)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            out.setdefault(node.target.id, []).append(node)
    return out


def parameters(node):
    """(name, default as source) of a stub function's arguments, `self` left out."""
    args = node.args
    plain = args.posonlyargs + args.args
    defaults = [None] * (len(plain) - len(args.defaults)) + [ast.unparse(d) for d in args.defaults]
    out = [(a.arg, d) for a, d in zip(plain, defaults) if a.arg != "self"]
    out += [(a.arg, ast.unparse(d) if d else None) for a, d in zip(args.kwonlyargs, args.kw_defaults)]
    if args.kwarg:
        out.append(("**" + args.kwarg.arg, None))
    return out


def runtime_parameters(obj):
    out = []
    for p in inspect.signature(obj).parameters.values():
        if p.name == "self":
            continue
        if p.kind is p.VAR_KEYWORD:
            out.append(("**" + p.name, None))
        else:
            out.append((p.name, None if p.default is p.empty else repr(p.default)))
    return out


def check_function(nodes, obj, where):
    for node in nodes:
        assert parameters(node) == runtime_parameters(obj), where
        assert ast.get_docstring(node) == inspect.getdoc(obj), where


def test_every_public_name_is_in_the_stubs():
    names = defined(stub_tree().body)
    assert set(rayfile.__all__) <= set(names)
    assert {n for n in names if not n.startswith("_")} <= set(rayfile.__all__)


def test_functions_have_the_runtimes_arguments_and_docstrings():
    for name, nodes in defined(stub_tree().body).items():
        if isinstance(nodes[0], ast.FunctionDef):
            check_function(nodes, getattr(rayfile, name), name)


def test_classes_have_the_runtimes_members_and_docstrings():
    for name, nodes in defined(stub_tree().body).items():
        if not isinstance(nodes[0], ast.ClassDef):
            continue
        cls, node = getattr(rayfile, name), nodes[0]
        assert ast.get_docstring(node) == inspect.getdoc(cls), name
        members = defined(node.body)
        if issubclass(cls, Exception):
            continue  # their attributes are set on each instance
        public = {m for m in vars(cls) if not m.startswith("_")}
        assert set(members) == public, name
        for member, member_nodes in members.items():
            value = vars(cls)[member]
            if isinstance(value, property) or type(value).__name__ == "getset_descriptor":
                assert ast.get_docstring(member_nodes[0]) == inspect.getdoc(value), f"{name}.{member}"
            else:
                check_function(member_nodes, value, f"{name}.{member}")


def test_every_argument_is_explained_by_help():
    functions = [rayfile.load, rayfile.loads, rayfile.render, rayfile.compare, rayfile.write]
    for obj in [rayfile.Scene.render, *functions]:
        doc = inspect.getdoc(obj)
        for name, _ in runtime_parameters(obj):
            assert f"\n{name.lstrip('*')}: " in doc, f"{obj.__name__} does not explain {name}"


def test_scene_errors_have_the_stubs_attributes():
    with pytest.raises(rayfile.SceneError) as caught:
        rayfile.loads("#SW x\n")
    stub = defined(defined(stub_tree().body)["SceneError"][0].body)
    assert set(stub) == {"file", "line", "column", "errors"}
    for attribute in stub:
        assert hasattr(caught.value, attribute), attribute
