"""One job per module, one idea per function: the sizes DESIGN.md's style sets."""

import ast
import io
import tokenize
from pathlib import Path

import pytest

LABKIT = Path(__file__).resolve().parents[1] / "labkit"
#: The compiled kernels keep their loops together for numba; every other module is held to it.
EXEMPT = {"vision/_fast.py"}
MAX_MODULE_LINES = 600
MAX_FUNCTION_CODE_LINES = 80

MODULES = sorted(p for p in LABKIT.rglob("*.py") if p.relative_to(LABKIT).as_posix() not in EXEMPT)


def code_lines(source: str, node: ast.AST) -> int:
    """Lines of a function that hold code: no docstring, comment-only or blank lines."""
    doc = set()
    body = getattr(node, "body", [])
    if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant) \
            and isinstance(body[0].value.value, str):
        doc = set(range(body[0].lineno, body[0].end_lineno + 1))
    lines = set()
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type in (tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT,
                        tokenize.ENDMARKER):
            continue
        for line in range(tok.start[0], tok.end[0] + 1):
            if node.lineno <= line <= node.end_lineno and line not in doc:
                lines.add(line)
    return len(lines)


@pytest.mark.parametrize("path", MODULES, ids=[p.relative_to(LABKIT).as_posix() for p in MODULES])
def test_module_and_function_sizes(path):
    source = path.read_text()
    assert source.count("\n") <= MAX_MODULE_LINES, f"{path.name} has grown a second job"
    long = [f"{n.name} ({code_lines(source, n)} lines)" for n in ast.walk(ast.parse(source))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
            and code_lines(source, n) > MAX_FUNCTION_CODE_LINES]
    assert not long, f"functions past {MAX_FUNCTION_CODE_LINES} lines of code in {path.name}: {long}"
