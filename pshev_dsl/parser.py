"""The parser: .pshev text -> `ast.StoredDefinition`, with syntax errors as `ParseError`s.

The lark LALR parser is built once per process from grammar.lark (lark caches its tables on
disk, so a new process only loads them).  `_ToAst` runs inside the parser (lark's inline
transformer: no intermediate tree) and builds the frozen dataclasses of `ast.py`, each with its
span.  `_SyntaxContext` phrases lark's errors for people from the parser's stack.  No lark
exception escapes from `parse_text` or `parse_file`.
"""
from __future__ import annotations

import dataclasses

from dataclasses import replace
from pathlib import Path

from . import ast, nesting
from .diagnostics import ParseError, Span, UsageError, register_source

_GRAMMAR_FILE = Path(__file__).with_name("grammar.lark")
_PARSER = None
_KEYWORD_TYPES: dict[str, str] = {}


KEYWORDS = frozenset("""
    algorithm and annotation block break class connect connector constant constrainedby der
    discrete each else elseif elsewhen encapsulated end enumeration equation expandable extends
    external false final flow for function if import impure in initial inner input loop model
    not operator or outer output package parameter partial protected public pure record
    redeclare replaceable return stream then true type when while within""".split())
UNSUPPORTED_KEYWORDS = {
    "pure": "'pure' function prefixes are not supported by pshev",
    "impure": "'impure' function prefixes are not supported by pshev",
}


def parse_text(text: str, file: str = "<string>") -> ast.StoredDefinition:
    """Parse the text of a .pshev file; raises ParseError for any syntax error."""
    register_source(file, text)
    from lark.exceptions import LarkError

    parser = _parser()
    _TO_AST.file = file
    try:
        stored = parser.parse(text)
        nesting.check(stored)
        return stored
    except _LexProblem as p:
        raise ParseError(p.message, p.span(file)) from None
    except LarkError as e:
        raise _phrase_lark_error(e, text, file) from None


def parse_file(path) -> ast.StoredDefinition:
    """Read and parse a file (UTF-8); a file that cannot be read is a UsageError."""
    name = str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise UsageError(f"cannot read '{name}': {e.strerror or e}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise _not_utf8(name, data, e) from None
    return parse_text(text, name)


def _not_utf8(name: str, data: bytes, e: UnicodeDecodeError) -> ParseError:
    """The error for a file that is not UTF-8 text, at the line and column of the bad byte."""
    line = data.count(b"\n", 0, e.start) + 1
    start_of_line = data.rfind(b"\n", 0, e.start) + 1
    col = len(data[start_of_line:e.start].decode("utf-8", errors="replace")) + 1
    what = "binary data" if b"\0" in data[:4096] else f"byte 0x{data[e.start]:02x}"
    return ParseError(f"{what}: a .pshev file must be UTF-8 text ({e.reason})",
                      Span(name, line, col))


# ------------------------------------------------------------------ the lark parser
class _LexProblem(Exception):
    """Raised from a lexer callback (reserved-but-unsupported word, unterminated comment)."""

    def __init__(self, token, message, width=None):
        super().__init__(message)
        self.token, self.message, self.width = token, message, width

    def span(self, file) -> Span:
        t = self.token
        if self.width is None:
            return _token_span(file, t)
        return Span(file, t.line, t.column, t.line, t.column + self.width)


class _TokenTracker:
    """lark post-lexer: turns `end` inside square brackets into SUBEND (`x[end]`), and
    remembers the last two tokens so that syntax errors can say what came before."""

    always_accept = ()

    def __init__(self):
        self.previous = self.current = None

    def process(self, stream):
        self.previous = self.current = None
        depth = 0
        for tok in stream:
            if tok.type == "LSQB":
                depth += 1
            elif tok.type == "RSQB":
                depth = max(depth - 1, 0)
            elif tok.type == "END" and depth:
                tok = tok.update(type="SUBEND")
            self.previous, self.current = self.current, tok
            yield tok


_TRACKER = _TokenTracker()


def _parser():
    """The process-wide lark parser, built (or loaded from lark's cache) on first use."""
    global _PARSER
    if _PARSER is None:
        from lark import Lark

        _PARSER = Lark(_GRAMMAR_FILE.read_text(encoding="utf-8"), parser="lalr",
                       lexer="basic", maybe_placeholders=True,
                       cache=_grammar_cache(), postlex=_TRACKER, transformer=_TO_AST,
                       # NAME must come last: lark 1.3 chains a user callback after its
                       # keyword check with a closure over the loop variable.
                       lexer_callbacks={"UNTERMINATED_COMMENT": _unterminated_comment,
                                        "NAME": _reserve})
        from lark import Token
        _TOKEN.append(Token)
        _KEYWORD_TYPES.update(_keyword_types(_PARSER))
        _DISPLAY.update(_terminal_display(_PARSER))
    return _PARSER


def _grammar_cache():
    """Where lark keeps the parser tables: beside this module, in its `__pycache__` (they
    belong to the installed toolchain, as its bytecode does, so an emptied or new model cache
    does not rebuild them: 1.4-2.4 s here), else $PSHEV_CACHE or ~/.cache/pshev (an
    installation this user does not own). lark checks a hash of the grammar and of the
    options (this path among them) inside, so a changed grammar is rebuilt. lark's cache is a
    pickle: where the file or its folder belongs to another user or is writable by others, or
    the folder cannot be made, that place is not used (never lark's shared temporary folder);
    with neither, the tables are built in memory."""
    import os

    root = os.environ.get("PSHEV_CACHE")
    user = Path(root) if root else Path.home() / ".cache" / "pshev"
    for folder in (_tables_folder(), user):
        path = _cache_file(folder)
        if path:
            return path
    return False


def _tables_folder() -> Path:
    return Path(__file__).resolve().parent / "__pycache__"


def _cache_file(folder: Path):
    """The tables' file in `folder` (made if missing), or False where it is not private."""
    import sys

    import lark

    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError:
        return False
    version = f"lark{lark.__version__}-py{sys.version_info[0]}{sys.version_info[1]}"
    path = folder / f"grammar-{version}.lark-cache"
    return str(path) if _private(folder) and (not path.exists() or _private(path)) else False


def _private(path: Path) -> bool:
    """Owned by this user and not writable by group or others."""
    import os

    try:
        st = path.stat()
    except OSError:
        return False
    return st.st_uid == os.getuid() and not st.st_mode & 0o022


def _keyword_types(parser) -> dict[str, str]:
    """Map each keyword spelled in the grammar to its terminal's name ('end' -> 'END')."""
    from lark.lexer import PatternStr

    return {t.pattern.value: t.name for t in parser.terminals
            if isinstance(t.pattern, PatternStr) and t.pattern.value in KEYWORDS}


def _terminal_display(parser) -> dict[str, str]:
    """How to name each terminal in a message: "';'", "'end'", "a name", ..."""
    from lark.lexer import PatternStr

    shown = {t.name: f"'{t.pattern.value}'" for t in parser.terminals
             if isinstance(t.pattern, PatternStr)}
    shown.update(NAME="a name", NUMBER="a number", STRING="a string", SUBEND="'end'",
                 INITIAL_EQUATION="'initial equation'", INITIAL_ALGORITHM="'initial algorithm'",
                 **{"$END": "the end of the file"})
    return shown


def _reserve(token):
    """Lexer callback: a NAME spelling a keyword is that keyword (keywords are reserved; the
    basic lexer already ensures it, this keeps it true with lark's contextual lexer too), and a
    Modelica keyword that pshev does not support is reported as such."""
    kind = _KEYWORD_TYPES.get(token.value)
    if kind is not None:
        return token.update(type=kind)
    if token.value in UNSUPPORTED_KEYWORDS:
        raise _LexProblem(token, UNSUPPORTED_KEYWORDS[token.value])
    return token


def _unterminated_comment(token):
    raise _LexProblem(token, "unterminated comment: this '/*' has no closing '*/'", width=2)


def _check_unique_literals(type_name: str, literals) -> None:
    seen = set()
    for lit in literals:
        if lit.name in seen:
            raise ParseError(f"enumeration '{type_name}' has the literal '{lit.name}' twice",
                             lit.span)
        seen.add(lit.name)


def _check_unique(class_name: str, elements) -> None:
    """Two components or nested classes of one name in one class, or two `extends` of one
    class, are an error at the second."""
    first: dict = {}
    for e in elements:
        if isinstance(e, (ast.Component, ast.ClassDef, ast.Extends)):
            extends = isinstance(e, ast.Extends)
            key = ("extends", e.name.dotted) if extends else e.name
            if key in first:
                what = f"'{e.name.dotted}' is extended" if extends else f"'{e.name}' is declared"
                where = first[key]
                raise ParseError(f"{what} twice in '{class_name}'" +
                                 (f" (first at line {where.line})" if where else ""), e.span)
            first[key] = e.span


def _shorten(text: str, width: int = 20) -> str:
    return text if len(text) <= width else f"{text[:8]}...{text[-8:]} ({len(text)} digits)"


def _token_span(file: str, tok) -> Span:
    return Span(file, tok.line, tok.column, tok.end_line, tok.end_column)


# ------------------------------------------------------------------ syntax errors for people
_DISPLAY: dict[str, str] = {}
_IGNORED = {"WHITESPACE", "LINE_COMMENT", "BLOCK_COMMENT", "UNTERMINATED_COMMENT"}
_EXPRESSION_START = {"NAME", "NUMBER", "STRING", "LPAR", "LBRACE", "LSQB", "TRUE", "FALSE",
                     "DER", "INITIAL", "MINUS", "PLUS", "EMINUS", "EPLUS", "NOT", "DOT",
                     "SUBEND"}
_OPERATORS = {"OR", "AND", "LT", "LE", "GT", "GE", "EQEQ", "NEQ", "PLUS", "MINUS", "EPLUS",
              "EMINUS", "STAR", "SLASH", "ESTAR", "ESLASH", "POW", "EPOW", "COLON"}
_NOISE = _OPERATORS | {"ANNOTATION", "STRING", "LSQB", "LPAR", "DOT", "FOR", "IF"}
_ORDER = ["SEMICOLON", "RPAR", "RSQB", "RBRACE", "COMMA", "EQUAL", "__ANON_0", "THEN", "LOOP",
          "END", "NAME", "EXPRESSION"]
_CLASS_KIND_TYPES = {"CLASS", "MODEL", "RECORD", "BLOCK", "CONNECTOR", "EXPANDABLE", "TYPE",
                     "PACKAGE", "FUNCTION", "OPERATOR", "EACH"}
_BLOCK_WORDS = {"IF": "if", "FOR": "for", "WHEN": "when", "WHILE": "while"}
_BOUNDARY_TOKENS = {"SEMICOLON", "THEN", "LOOP", "ELSE", "EQUATION", "INITIAL_EQUATION",
                    "ALGORITHM", "INITIAL_ALGORITHM", "PUBLIC", "PROTECTED"}
_SECTION_KIND = {"EQUATION": "equation", "INITIAL_EQUATION": "equation",
                 "ALGORITHM": "statement", "INITIAL_ALGORITHM": "statement",
                 "PUBLIC": "element", "PROTECTED": "element", "class_kind": "element"}


def _phrase_lark_error(e, text: str, file: str) -> ParseError:
    """Turn any lark error into a ParseError that says what was found and what was expected."""
    from lark.exceptions import UnexpectedCharacters, UnexpectedToken

    if isinstance(e, UnexpectedCharacters):
        return _bad_character(e, text, file)
    if isinstance(e, UnexpectedToken):
        return _SyntaxContext(e, text, file).error()
    line = getattr(e, "line", 1) or 1
    col = getattr(e, "column", 1) or 1
    return ParseError(f"syntax error: {e}", Span(file, line, col))


def _bad_character(e, text: str, file: str) -> ParseError:
    pos = e.pos_in_stream
    ch = text[pos] if 0 <= pos < len(text) else ""
    span = Span(file, e.line, e.column, e.line, e.column + 1)
    if ch == '"':
        return ParseError("unterminated string: this '\"' has no closing '\"'", span)
    if ch == "'":
        return ParseError("quoted names ('...') are not supported by pshev; "
                          "strings use double quotes", span)
    shown = ch if ch.isprintable() and ch else repr(ch)
    return ParseError(f"unexpected character '{shown}'", span)


class _SyntaxContext:
    """An UnexpectedToken from lark, read together with the parser's value stack."""

    def __init__(self, e, text, file):
        self.e, self.text, self.file = e, text, file
        self.tok = e.token
        ip = getattr(e, "interactive_parser", None)
        self.stack = list(ip.parser_state.value_stack) if ip is not None else []
        self.expected = {t for t in (_accepted(ip) or e.expected or ()) if t not in _IGNORED}
        cur, prev = _TRACKER.current, _TRACKER.previous
        same = cur is not None and getattr(cur, "start_pos", None) == self.tok.start_pos \
            and self.tok.type != "$END"
        self.prev = prev if same else cur

    # ---------------------------------------------------------- the message
    def error(self) -> ParseError:
        for rule in (self.end_mismatch, self.reserved_word, self.equation_among_elements,
                     self.wrong_assignment, self.missing_semicolon, self.end_of_file):
            found = rule()
            if found is not None:
                message, span = found
                return ParseError(message, span, notes=self.notes())
        return ParseError(self.generic(), self.tok_span(), notes=self.notes())

    def generic(self) -> str:
        wanted = self.summary()
        if wanted:
            return f"expected {wanted}, found {self.found()}"
        if self.tok.type != "$END" and not any(_kind(v) == "class_kind" for v in self.stack):
            return (f"expected a class definition (such as 'model M ... end M;'), "
                    f"found {self.found()}")
        found = self.found()
        return f"unexpected {found[4:] if found.startswith('the ') else found}"

    def wrong_assignment(self):
        """`:=` in an equation, or `=` in an algorithm section."""
        if self.tok.type not in ("__ANON_0", "EQUAL"):
            return None
        _, section = self.construct()
        if section == "equation" and self.tok.type == "__ANON_0":
            return ("':=' assigns in algorithm sections; an equation is written with '='",
                    self.tok_span())
        if section == "statement" and self.tok.type == "EQUAL" and "__ANON_0" in self.expected:
            return ("'=' is for equations; a statement in an algorithm section assigns "
                    "with ':='", self.tok_span())
        return None

    def reserved_word(self):
        if self.tok.value not in KEYWORDS or "NAME" not in self.expected:
            return None
        if self.tok.value == "each" and self.prev is not None and self.prev.value == "final":
            return "'each' must come before 'final'", self.tok_span()
        if self.tok.value == "extends" and self.prev is not None \
                and self.prev.type in _CLASS_KIND_TYPES:
            return (f"class extends ('{self.prev.value} extends ...') is not supported by "
                    "pshev; redeclare the class with a short definition or extend it in a "
                    "new class", self.tok_span())
        if "NUMBER" in self.expected:  # an expression may start here: not a name slot
            return None
        used_as_name = self.text[self.tok.end_pos:].lstrip()[:1] in (";", "=", "(", "[", ",")
        if not used_as_name and ("SEMICOLON" in self.expected or self.tok.value in _PREFIX_RANK
                                 or self.tok.type in _CLASS_KIND_TYPES):
            return None  # more likely a missing ';' or a misplaced prefix than a bad name
        if self.tok.type in self.expected:
            return None
        return (f"'{self.tok.value}' is a reserved word and cannot be used as a name",
                self.tok_span())

    def equation_among_elements(self):
        if self.tok.type not in ("EQUAL", "__ANON_0"):
            return None
        items, section = self.construct()
        kinds = [_kind(v) for v in items]
        if section != "element" or kinds[:1] != ["prefixes"] or len(kinds) < 2 \
                or not set(kinds[1:]) <= {"NAME", "DOT", "name", "type_specifier"}:
            return None
        return (f"unexpected {self.found()}: this looks like an equation, but equations belong "
                "after 'equation' (declarations look like 'Real x = 1;')", self.tok_span())

    def missing_semicolon(self):
        if "SEMICOLON" not in self.expected:
            return None
        what = self.what_precedes()
        if what is None:
            return None
        if self.tok.type == "$END" or (self.prev is not None
                                       and self.tok.line > self.prev.end_line):
            return f"expected ';' after {what}", self.after_prev_span()
        return f"expected ';' after {what}, found {self.found()}", self.tok_span()

    def end_mismatch(self):
        if self.prev is None or self.prev.type != "END":
            return None
        tok = self.tok
        open_block = next((w for t, w in _BLOCK_WORDS.items() if t in self.expected), None)
        cls = self.open_class()
        if open_block is None and "NAME" in self.expected and cls is not None:
            if tok.type in _BLOCK_WORDS:
                return (f"'end {tok.value}' does not close anything here: no '{tok.value}' is "
                        f"open; expected 'end {cls[1]};'", self.tok_span())
            return (f"expected the class name after 'end' (write 'end {cls[1]};')",
                    self.tok_span())
        if open_block is not None:
            shown = f"'end {tok.value}'" if tok.type in _BLOCK_WORDS or tok.type == "NAME" \
                else f"'end' followed by {self.found()}"
            return (f"expected 'end {open_block}' to close the '{open_block}', found {shown}",
                    self.tok_span())
        return None

    def end_of_file(self):
        if self.tok.type != "$END":
            return None
        cls = self.open_class()
        if cls is None:
            return f"unexpected end of file; expected {self.summary() or 'more'}", \
                self.after_prev_span()
        kind, name, line = cls
        return (f"unexpected end of file: '{kind} {name}' (line {line}) is not closed; "
                f"expected 'end {name};'", self.after_prev_span())

    def notes(self):
        prev = self.prev
        if prev is not None and prev.type == "STRING" and prev.end_line > prev.line:
            return (f"the string that starts at line {prev.line} runs over "
                    f"{prev.end_line - prev.line + 1} lines; is a closing '\"' missing?",)
        return ()

    # ---------------------------------------------------------- describing tokens
    def found(self) -> str:
        tok = self.tok
        if tok.type == "$END":
            return "the end of the file"
        if tok.type == "NAME":
            return f"the name '{tok.value}'"
        if tok.type == "NUMBER":
            return f"the number {tok.value}"
        if tok.type == "STRING":
            text = " ".join(tok.value.split())
            if len(text) > 24:
                text = text[:20] + '..."'
            return f"the string {text}"
        return _DISPLAY.get(tok.type, f"'{tok.value}'")

    def summary(self) -> str:
        names = set(self.expected)
        if {"NAME", "NUMBER", "LPAR"} <= names:
            names = (names - _EXPRESSION_START) | {"EXPRESSION"}
        quiet = names - _NOISE
        if "RPAR" in quiet:  # '=' after a name inside a call (named argument) is rarely meant
            quiet.discard("EQUAL")
        names = quiet or names
        if len(names) > 4:
            return ""
        order = {n: i for i, n in enumerate(_ORDER)}
        shown = [("an expression" if n == "EXPRESSION" else _DISPLAY.get(n, n))
                 for n in sorted(names, key=lambda n: (order.get(n, len(order)), n))]
        if len(shown) == 1:
            return shown[0]
        return ", ".join(shown[:-1]) + " or " + shown[-1]

    def tok_span(self) -> Span:
        tok = self.tok
        if tok.type == "$END":
            return self.after_prev_span()
        return _token_span(self.file, tok)

    def after_prev_span(self) -> Span:
        p = self.prev
        if p is None:
            return Span(self.file, 1, 1)
        return Span(self.file, p.end_line, p.end_column, p.end_line, p.end_column + 1)

    # ---------------------------------------------------------- reading the value stack
    def construct(self):
        """The values of the construct being read, and the kind of section it is in."""
        items, i = [], len(self.stack) - 1
        while i >= 0 and not _is_boundary(self.stack[i]):
            items.append(self.stack[i])
            i -= 1
        items.reverse()
        if i >= 0 and _kind(self.stack[i]) == "class_kind":
            items = [v for v in items[1:] if _kind(v) != "description"]
        section = next((_SECTION_KIND[_kind(v)] for v in reversed(self.stack[:i + 1])
                        if _kind(v) in _SECTION_KIND), "element")
        return items, section

    def what_precedes(self):
        """'the declaration of 'J'', 'the equation 'x = 1'', "'end Foo'", ... or None."""
        items, section = self.construct()
        if not items:
            return None
        kinds = [_kind(v) for v in items]
        if len(items) >= 2 and kinds[-2] == "END":
            return f"'end {items[-1].value}'"
        if section == "element":
            return self.element_phrase(items, kinds)
        code = self.source_of(items)
        if section == "equation":
            return f"the equation '{code}'" if code else "the equation"
        return f"the statement '{code}'" if code else "the statement"

    def element_phrase(self, items, kinds):
        if kinds[0] == "IMPORT":
            return "the import"
        if kinds[0] == "EXTENDS":
            return "the extends clause"
        if "type_specifier" in kinds or "global_type_specifier" in kinds:
            name = None
            for v in items:
                if _kind(v) == "NAME":
                    name = v.value
                elif _kind(v) == "component_declaration":
                    name = v.value[0]
            if name is None:
                return None
            return f"the declaration of '{name}'"
        return None

    def source_of(self, items) -> str:
        begin = _begin(items[0])
        if begin is None or self.prev is None:
            return ""
        lines = self.text.splitlines(keepends=True)
        start = sum(len(s) for s in lines[:begin[0] - 1]) + begin[1] - 1
        code = " ".join(self.text[start:self.prev.end_pos].split())
        return code if len(code) <= 40 else code[:37] + "..."

    def open_class(self):
        """(kind, name, line) of the innermost class whose 'end' has not been read yet."""
        for i in range(len(self.stack) - 2, -1, -1):
            v = self.stack[i]
            if _kind(v) == "class_kind" and _kind(self.stack[i + 1]) == "NAME":
                kind = " ".join(t.value for t in v.value)
                return kind, self.stack[i + 1].value, self.stack[i + 1].line
        return None


def _accepted(ip) -> set:
    """The terminals the parser would really accept here (LALR's table merges lookaheads of
    similar states, so its expected set can name tokens that would fail a step later)."""
    if ip is None:
        return set()
    try:
        return ip.accepts()
    except Exception:  # a courtesy for the message; lark's table set is the fallback
        return set()


def _kind(v) -> str:
    """The token type, or the kind of a parsed piece, of a value on lark's stack."""
    if isinstance(v, _Part):
        return v.kind
    return getattr(v, "type", None) or getattr(v, "data", None) or ""


def _is_boundary(v) -> bool:
    k = _kind(v)
    return k in _BOUNDARY_TOKENS or k == "class_kind" or k.startswith("__")


# ------------------------------------------------------------------ spans
def _begin(c):
    """(line, col) where a child (token, AST node or _Part) begins, or None."""
    line = getattr(c, "line", None)
    if line is not None and not isinstance(c, Span):
        return line, c.column
    s = getattr(c, "span", None)
    return (s.line, s.col) if s is not None else None


def _finish(c):
    line = getattr(c, "end_line", None)
    if line is not None and not isinstance(c, Span):
        return line, c.end_column
    s = getattr(c, "span", None)
    return (s.end_line, s.end_col) if s is not None else None


class _Part:
    """An intermediate result of the inline transformer: a kind, a value and a span."""

    __slots__ = ("kind", "value", "span")

    def __init__(self, kind, value, span=None):
        self.kind, self.value, self.span = kind, value, span


# ------------------------------------------------------------------ operators
_LEVEL = {"or": 1, "and": 2, "<": 4, "<=": 4, ">": 4, ">=": 4, "==": 4, "<>": 4,
          "+": 5, "-": 5, ".+": 5, ".-": 5, "*": 6, "/": 6, ".*": 6, "./": 6, "^": 7, ".^": 7}
_NOT_LEVEL, _SIGN_LEVEL, _RELATION_LEVEL, _POWER_LEVEL = 3, 5, 4, 7
_UNARY = {"-": "-", "+": "+", ".-": "-", ".+": "+", "not": "not"}


class _Operators:
    """Modelica precedence over the flat `operand (op operand)*` sequence of the grammar."""

    def __init__(self, items, to_ast):
        self.items, self.i, self.to_ast = items, 0, to_ast
        self.depth = 0

    def expression(self, level=1):
        self.depth += 1  # `^` chains and `not not ...` recurse here, one level each
        if self.depth > nesting.MAX_EXPRESSION:
            self.to_ast.error(f"expressions nested more than {nesting.MAX_EXPRESSION} deep; "
                              f"pshev supports at most {nesting.MAX_EXPRESSION} levels",
                              self.items[self.i - 1])
        left = self._expression(level)
        self.depth -= 1
        return left

    def _expression(self, level):
        left = self.operand(level)
        items = self.items
        while self.i < len(items):
            op = items[self.i]
            op_level = _LEVEL[op.value]
            if op_level < level:
                break
            self.i += 1
            right = self.expression(op_level if op_level == _POWER_LEVEL else op_level + 1)
            left = ast.BinaryOp(op.value, left, right, span=self.to_ast.span_of(left, right))
            if op_level == _RELATION_LEVEL and self.i < len(items) \
                    and _LEVEL[items[self.i].value] == _RELATION_LEVEL:
                self.to_ast.error(f"comparisons cannot be chained: write '(a {op.value} b) and "
                                  f"(b {items[self.i].value} c)'", items[self.i])
        return left

    def operand(self, level):
        item = self.items[self.i]
        self.i += 1
        if not isinstance(item, _TOKEN[0]):
            return item
        word = item.value
        limit, inner = ((_NOT_LEVEL, _RELATION_LEVEL) if word == "not"
                        else (_SIGN_LEVEL, _SIGN_LEVEL + 1))
        if level > limit:
            before = self.items[self.i - 2].value
            self.to_ast.error(f"'{word}' cannot follow '{before}': Modelica allows it only at "
                              f"the start of an expression; write '{before} ({word} ...)'", item)
        operand = self.expression(inner)
        return ast.UnaryOp(_UNARY[word], operand, span=self.to_ast.span_of(item, operand))


_TOKEN: list = []  # [lark.Token], filled when the parser is built
_PREFIX_RANK = {"redeclare": 0, "final": 1, "inner": 2, "outer": 3, "replaceable": 4,
                "encapsulated": 5, "partial": 6, "flow": 7, "stream": 7, "discrete": 8,
                "parameter": 8, "constant": 8, "input": 9, "output": 9}
_TYPE_PREFIXES = {"flow", "stream", "discrete", "parameter", "constant", "input", "output"}
_CLASS_PREFIXES = {"final", "encapsulated", "partial"}
_REPLACING = {"replaceable", "redeclare"}
_ESCAPES = {"'": "'", '"': '"', "?": "?", "\\": "\\", "a": "\a", "b": "\b", "f": "\f",
            "n": "\n", "r": "\r", "t": "\t", "v": "\v"}


# ------------------------------------------------------------------ parse actions -> AST
class _ToAst:
    """lark inline transformer: one method per rule (or alias), called with its children."""

    def __init__(self):
        self.file = "<string>"

    # ---------------------------------------------------------- helpers
    def span(self, ch) -> Span | None:
        first = last = None
        for c in ch:
            first = _begin(c)
            if first is not None:
                break
        if first is None:
            return None
        for c in reversed(ch):
            last = _finish(c)
            if last is not None:
                break
        return Span(self.file, first[0], first[1], last[0], last[1])

    def span_of(self, a, b) -> Span | None:
        return self.span((a, b))

    def error(self, message, where):
        span = where if isinstance(where, Span) else _token_span(self.file, where)
        raise ParseError(message, span)

    # ---------------------------------------------------------- stored definition
    def start(self, ch):
        within = within_span = None
        classes = []
        for c in ch:
            if isinstance(c, _Part):
                within, within_span = c.value, c.span
            else:
                classes.append(c)
        return ast.StoredDefinition(tuple(classes), within, self.file, self.span(ch),
                                    within_span)

    def within_clause(self, ch):
        """`within A.B;` -> 'A.B'; `within;` (a top-level class) -> ''."""
        keyword, name = ch
        span = self.span(ch)
        return _Part("within", name.value if name is not None else "", span)

    def stored_class(self, ch):
        return self.apply_class_prefixes(ch[0], ch[1])

    def element_class(self, ch):
        prefixes, cls, constraint = ch
        cls = self.apply_class_prefixes(prefixes, cls, _CLASS_PREFIXES | _REPLACING)
        return self.constrained_class(cls, constraint)

    def constrained_class(self, cls, constraint):
        """A class with its `constrainedby` clause (only after `replaceable`)."""
        if constraint is None:
            return cls
        if not cls.replaceable:
            self.error("'constrainedby' needs a replaceable class: write 'replaceable "
                       f"{cls.kind} {cls.name} = ... constrainedby ...'", constraint.span)
        description = cls.description or constraint.value[1]
        return replace(cls, constraint=constraint.value[0], description=description)

    def apply_class_prefixes(self, prefixes, cls, allowed=_CLASS_PREFIXES):
        tokens = prefixes.value
        if not tokens:
            return cls
        words = self.check_order(tokens)
        for tok in tokens:
            if tok.value in _TYPE_PREFIXES:
                self.error(f"'{tok.value}' applies to components, not to classes", tok)
            if tok.value not in allowed:
                self.error(f"'{tok.value}' classes are not supported by pshev"
                           if tok.value not in _REPLACING else
                           f"'{tok.value}' applies to classes inside a class, not to a class "
                           "of its own file", tok)
        return replace(cls, final="final" in words, partial="partial" in words,
                       encapsulated="encapsulated" in words,
                       replaceable="replaceable" in words, redeclare="redeclare" in words,
                       span=self.span_of(prefixes, cls))

    def constraining_clause(self, ch):
        _, type_part, cmod, comment = ch
        constraint = ast.Constraint(type_part.value, cmod, span=self.span(ch[:3]))
        return _Part("constraint", (constraint, comment.value[0]), self.span(ch))

    # ---------------------------------------------------------- prefixes
    def prefixes(self, ch):
        return _Part("prefixes", ch, self.span(ch))

    def check_order(self, tokens) -> set:
        seen: dict[int, object] = {}
        last = -1
        for tok in tokens:
            rank = _PREFIX_RANK[tok.value]
            if rank in seen:
                other = seen[rank].value
                if other == tok.value:
                    self.error(f"'{tok.value}' is given twice", tok)
                self.error(f"'{other}' and '{tok.value}' cannot both be given", tok)
            if rank < last:
                self.error(f"'{tok.value}' must come before '{seen[last].value}'", tok)
            seen[rank] = tok
            last = rank
        return {t.value for t in tokens}

    def component_prefixes(self, tokens, allowed=None) -> ast.Prefixes:
        if not tokens:
            return _NO_PREFIXES
        words = self.check_order(tokens)
        for tok in tokens:
            if tok.value in ("encapsulated", "partial"):
                self.error(f"'{tok.value}' applies to classes, not to components", tok)
            if allowed is not None and tok.value not in allowed:
                self.error(f"'{tok.value}' is not allowed here", tok)
        variability = next((w for w in ("parameter", "constant", "discrete") if w in words), "")
        causality = next((w for w in ("input", "output") if w in words), "")
        return ast.Prefixes(variability=variability, causality=causality,
                            flow="flow" in words, stream="stream" in words,
                            final="final" in words, inner="inner" in words,
                            outer="outer" in words, replaceable="replaceable" in words,
                            redeclare="redeclare" in words)

    # ---------------------------------------------------------- classes
    def class_kind(self, ch):
        return _Part("class_kind", ch, self.span(ch))

    def class_definition(self, ch):
        kind_part, body = ch
        kind_tokens = kind_part.value
        kind = kind_tokens[-1].value
        expandable = kind_tokens[0].value == "expandable"
        span = self.span(ch)
        if body.kind == "short_class":
            return self.short_class_def(span, kind, expandable, body.value)
        if body.kind == "enum_class":
            return self.enum_class_def(span, kind_tokens[0], body.value)
        return self.long_class_def(span, kind_tokens, expandable, body.value)

    def long_class_def(self, span, kind_tokens, expandable, body):
        name_tok, description, sections, end_tok = body
        name = name_tok.value
        if end_tok.value != name:
            written = " ".join(t.value for t in kind_tokens)
            self.error(f"'end {end_tok.value}' does not match '{written} {name}'", end_tok)
        elements, equations, initial_eqs, algorithms, annotations = [], [], [], [], []
        external = None
        for sec in sections:
            kind, items, flag = sec.value
            if external is not None:
                self.error("the external clause must be the last section of a function",
                           sec.span)
            if kind == "external":
                external = items
                annotations.extend(flag)
                if kind_tokens[-1].value != "function":
                    self.error("only a function can have an external clause", sec.span)
                continue
            for item in items:
                if isinstance(item, ast.Modification):
                    annotations.append(item)
                elif kind == "elements":
                    elements.extend(_protect(item) if flag else _as_list(item))
                elif kind == "equations":
                    (initial_eqs if flag else equations).append(item)
            if kind == "algorithm":
                statements = tuple(i for i in items if not isinstance(i, ast.Modification))
                algorithms.append(ast.Algorithm(statements, flag, sec.span))
        _check_unique(name, elements)
        return ast.ClassDef(name=name, kind=kind_tokens[-1].value, elements=tuple(elements),
                            equations=tuple(equations), initial_equations=tuple(initial_eqs),
                            algorithms=tuple(algorithms), expandable=expandable,
                            description=description.value if description else "",
                            annotation=_merge_annotations(annotations), external=external,
                            span=span)

    def short_class_def(self, span, kind, expandable, body):
        name_tok, prefixes, type_part, dims, cmod, comment = body
        short_prefixes = self.component_prefixes(prefixes.value, allowed=_TYPE_PREFIXES)
        base = ast.Extends(type_part.value, cmod, span=self.span((type_part, cmod)))
        description, annotation = comment.value
        return ast.ClassDef(name=name_tok.value, kind=kind, elements=(base,),
                            expandable=expandable, description=description,
                            annotation=annotation, short_prefixes=short_prefixes,
                            short_dims=dims.value if dims else (), span=span)

    def enum_class_def(self, span, kind_tok, body):
        name_tok, _, *literals, _, comment = body
        if kind_tok.value != "type":
            self.error(f"an enumeration is a type: write 'type {name_tok.value} = "
                       "enumeration(...)'", kind_tok)
        literals = tuple(lit.value for lit in literals if lit is not None)
        _check_unique_literals(name_tok.value, literals)
        description, annotation = comment.value
        return ast.ClassDef(name=name_tok.value, kind="type", description=description,
                            annotation=annotation, enumeration=literals, span=span)

    def enum_literal(self, ch):
        name_tok, comment = ch
        return _Part("enum_literal", ast.EnumLiteral(name_tok.value, comment.value[0],
                                                     _token_span(self.file, name_tok)))

    def enum_class(self, ch):
        return _Part("enum_class", ch, self.span(ch))

    def long_class(self, ch):
        return _Part("long_class", ch, self.span(ch))

    def short_class(self, ch):
        return _Part("short_class", ch, self.span(ch))

    def composition(self, ch):
        return ch

    def element_list(self, ch):
        return _Part("section", ("elements", ch, False), self.span(ch))

    def public_section(self, ch):
        return ch[0]

    def protected_section(self, ch):
        sec = ch[0]
        return _Part("section", ("elements", sec.value[1], True), sec.span)

    def equation_section(self, ch):
        items = [c for c in ch[1:]]
        return _Part("section", ("equations", items, ch[0].type == "INITIAL_EQUATION"),
                     self.span(ch))

    def algorithm_section(self, ch):
        items = [c for c in ch[1:]]
        return _Part("section", ("algorithm", items, ch[0].type == "INITIAL_ALGORITHM"),
                     self.span(ch))

    def external_clause(self, ch):
        """(the External, the class annotations that follow it)."""
        _, language, call, annotation, *rest = ch
        lang = self.string_value(language) if language is not None else "C"
        function, args, result = call.value if call is not None else (None, (), None)
        ext = ast.External(lang, function, args, result, annotation, span=self.span(ch))
        return _Part("section", ("external", ext, [a for a in rest if a is not None]),
                     self.span(ch))

    def external_call(self, ch, result=None):
        func, args = ch
        if len(func.parts) != 1 or func.parts[0].subscripts or func.global_:
            self.error("the external function is named by a plain C identifier", func.span)
        positional, named = args.value
        if named:
            self.error("an external call takes positional arguments only", func.span)
        return _Part("external_call", (func.parts[0].name, positional, result), self.span(ch))

    def external_call_result(self, ch):
        result, func, args = ch
        return self.external_call([func, args], result)

    # ---------------------------------------------------------- imports and extends
    def import_alias(self, ch):
        return ast.Import(ch[2].value, alias=ch[1].value, span=self.span(ch))

    def import_plain(self, ch):
        return ast.Import(ch[1].value, span=self.span(ch))

    def import_wildcard(self, ch):
        return ast.Import(ch[1].value, wildcard=True, span=self.span(ch))

    def import_names(self, ch):
        names = tuple(t.value for t in ch[2:-2])
        return ast.Import(ch[1].value, names=names, span=self.span(ch))

    def extends_clause(self, ch):
        return ast.Extends(ch[1].value, ch[2], span=self.span(ch[:3]))

    def name(self, ch):
        if len(ch) == 1:
            return _Part("name", ch[0].value, _token_span(self.file, ch[0]))
        return _Part("name", f"{ch[0].value}.{ch[1].value}", self.span(ch))

    def type_specifier(self, ch, global_=False):
        part = ch[0]
        parts = tuple(ast.RefPart(p) for p in part.value.split("."))
        return _Part("type_specifier", ast.ComponentRef(parts, global_, span=part.span),
                     part.span)

    def global_type_specifier(self, ch):
        return self.type_specifier(ch, True)

    # ---------------------------------------------------------- components
    def component_clause(self, ch):
        prefixes = self.component_prefixes(ch[0].value)
        type_name = ch[1].value
        type_dims = ch[2].value if ch[2] is not None else ()
        constraint = self.component_constraint(prefixes, ch[-1])
        out = []
        for decl in ch[3:-1]:
            name, dims, mod, cond, comment = decl.value
            description, annotation = comment.value
            if constraint is not None:
                description = description or ch[-1].value[1]
            out.append(ast.Component(name=name, type_name=type_name, prefixes=prefixes,
                                     dims=type_dims + dims, modification=mod, condition=cond,
                                     description=description, annotation=annotation,
                                     constraint=constraint, span=decl.span))
        return out

    def component_constraint(self, prefixes, part):
        if part is None:
            return None
        if not prefixes.replaceable:
            self.error("'constrainedby' needs a replaceable component: write 'replaceable' "
                       "before its type", part.span)
        return part.value[0]

    def component_declaration(self, ch):
        name, dims, mod, cond, comment = ch
        value = (name.value, dims.value if dims else (), mod, cond, comment)
        return _Part("component_declaration", value, _token_span(self.file, name))

    def condition(self, ch):
        return ch[0]

    # ---------------------------------------------------------- modifications
    def modification(self, ch):
        cmod, value = ch
        return ast.Modification(cmod.arguments, value, span=self.span(ch))

    def binding(self, ch):
        return ast.Modification((), ch[0], span=ch[0].span)

    def class_modification(self, ch):
        args = tuple(c for c in ch[1:-1] if c is not None)
        return ast.Modification(args, None, span=self.span(ch))

    def element_modification(self, ch):
        each, final, name, mod, description = ch
        return ast.ElementModification(name.value, mod, each=each is not None,
                                       final=final is not None,
                                       description=description.value if description else "",
                                       span=self.span(ch))

    def element_redeclaration(self, ch):
        _, each, prefix_part, type_part, type_dims, name, dims, mod, comment, cons = ch
        prefixes = self.component_prefixes(prefix_part.value,
                                           allowed=_TYPE_PREFIXES | {"final", "replaceable"})
        description, annotation = comment.value
        dims = (type_dims.value if type_dims else ()) + (dims.value if dims else ())
        comp = ast.Component(name=name.value, type_name=type_part.value,
                             prefixes=replace(prefixes, redeclare=True), dims=dims,
                             modification=mod, description=description, annotation=annotation,
                             constraint=self.component_constraint(prefixes, cons),
                             span=_token_span(self.file, name))
        return ast.Redeclaration(comp, each=each is not None, final=prefixes.final,
                                 span=self.span(ch))

    def class_redeclaration(self, ch):
        """`redeclare [each] [final] [replaceable] model F = Type(mods)` in a modifier."""
        _, each, prefix_part, cls, cons = ch
        allowed = {"final", "replaceable"}
        cls = self.apply_class_prefixes(prefix_part, cls, allowed)
        if not cls.elements or not isinstance(cls.elements[0], ast.Extends) \
                or cls.short_prefixes is None:
            self.error(f"a class redeclared in a modifier is a short definition: write "
                       f"'redeclare {cls.kind} {cls.name} = OtherClass(...)'", cls.span)
        cls = self.constrained_class(replace(cls, redeclare=True), cons)
        return ast.Redeclaration(None, each=each is not None, final=cls.final, cls=cls,
                                 span=self.span(ch))

    def annotation(self, ch):
        return ast.Modification(ch[1].arguments, None, span=self.span(ch))

    def comment(self, ch):
        description, annotation = ch
        return _Part("comment", (description.value if description else "", annotation))

    def description(self, ch):
        return _Part("description", "".join(self.string_value(t) for t in ch), self.span(ch))

    def string_value(self, tok) -> str:
        raw = tok.value[1:-1]
        if "\\" not in raw:
            return raw
        out, i = [], 0
        while i < len(raw):
            c = raw[i]
            if c != "\\":
                out.append(c)
                i += 1
                continue
            esc = raw[i + 1]
            if esc not in _ESCAPES:
                self.bad_escape(tok, raw, i)
            out.append(_ESCAPES[esc])
            i += 2
        return "".join(out)

    def bad_escape(self, tok, raw, i):
        before = raw[:i]
        line = tok.line + before.count("\n")
        col = i - before.rfind("\n") if "\n" in before else tok.column + 1 + i
        self.error(f"unknown escape sequence '\\{raw[i + 1]}' in a string "
                   "(known: \\\" \\' \\\\ \\n \\t \\r \\a \\b \\f \\v \\?)",
                   Span(self.file, line, col, line, col + 2))

    # ---------------------------------------------------------- equations
    def equation(self, ch):
        return ch[0]

    def eq_simple(self, ch):
        lhs, rhs = ch
        if rhs is not None:
            return ast.EqSimple(lhs, rhs, span=self.span(ch))
        if isinstance(lhs, ast.Call):
            return ast.EqCall(lhs, span=lhs.span)
        self.error("this equation has no '=' (only a function call such as assert(...) may "
                   "stand alone)", lhs.span)

    def eq_tuple(self, ch):
        return ast.EqTuple(tuple(ch[1:-2]), self.call(ch[-2:]), span=self.span(ch))

    def eq_block(self, ch):
        return tuple(ch)

    st_block = eq_block
    for_indices = eq_block

    def if_equation(self, ch):
        branches = ((ch[1], ch[2]),) + tuple(ch[3:-2])
        return ast.EqIf(branches, ch[-2] or (), span=self.span(ch))

    def elseif_equation(self, ch):
        return (ch[0], ch[1])

    elsewhen_equation = elseif_equation
    elseif_statement = elseif_equation
    elsewhen_statement = elseif_equation
    elseif_expression = elseif_equation

    def for_equation(self, ch):
        return ast.EqFor(ch[1], ch[2], span=self.span(ch))

    def connect_clause(self, ch):
        return ast.EqConnect(ch[1], ch[2], span=self.span(ch))

    def when_equation(self, ch):
        branches = ((ch[1], ch[2]),) + tuple(ch[3:-1])
        return ast.EqWhen(branches, span=self.span(ch))

    def for_index(self, ch):
        return (ch[0].value, ch[1])

    # ---------------------------------------------------------- statements
    def statement(self, ch):
        return ch[0]

    def st_assign(self, ch):
        return ast.StAssign(ch[0], ch[1], span=self.span(ch))

    def st_call(self, ch):
        return ast.StCall(self.call(ch), span=self.span(ch))

    def st_tuple_assign(self, ch):
        targets = tuple(ch[1:-2])
        return ast.StTupleAssign(targets, self.call(ch[-2:]), span=self.span(ch))

    def st_break(self, ch):
        return ast.StBreak(span=self.span(ch))

    def st_return(self, ch):
        return ast.StReturn(span=self.span(ch))

    def if_statement(self, ch):
        branches = ((ch[1], ch[2]),) + tuple(ch[3:-2])
        return ast.StIf(branches, ch[-2] or (), span=self.span(ch))

    def for_statement(self, ch):
        return ast.StFor(ch[1], ch[2], span=self.span(ch))

    def while_statement(self, ch):
        return ast.StWhile(ch[1], ch[2], span=self.span(ch))

    def when_statement(self, ch):
        branches = ((ch[1], ch[2]),) + tuple(ch[3:-1])
        return ast.StWhen(branches, span=self.span(ch))

    # ---------------------------------------------------------- expressions
    def if_expression(self, ch):
        branches = ((ch[1], ch[2]),) + tuple(ch[3:-1])
        return ast.IfExpr(branches, ch[-1], span=self.span(ch))

    def range(self, ch):
        return ast.Range(ch[0], None, ch[1], span=self.span(ch))

    def range3(self, ch):
        return ast.Range(ch[0], ch[1], ch[2], span=self.span(ch))

    def operation(self, ch):
        return _Operators(ch, self).expression()

    def number(self, ch):
        text = ch[0].value
        value = float(text)
        if value == float("inf"):
            self.error(f"the number {_shorten(text)} is too large: a Real is at most about "
                       "1.8e308", ch[0])
        if text.isdigit():
            value = int(text)
        return ast.Number(value, span=_token_span(self.file, ch[0]))

    def string(self, ch):
        return ast.String(self.string_value(ch[0]), span=_token_span(self.file, ch[0]))

    def true(self, ch):
        return ast.Boolean(True, span=_token_span(self.file, ch[0]))

    def false(self, ch):
        return ast.Boolean(False, span=_token_span(self.file, ch[0]))

    def end(self, ch):
        return ast.End(span=_token_span(self.file, ch[0]))

    def colon(self, ch):
        return ast.Colon(span=_token_span(self.file, ch[0]))

    def call(self, ch):
        func, args = ch
        if not isinstance(func, ast.ComponentRef):  # `der` or `initial`
            span = _token_span(self.file, func)
            func = ast.ComponentRef((ast.RefPart(func.value, span=span),), span=span)
        positional, named = args.value
        return ast.Call(func, positional, named, span=self.span(ch))

    der_call = call
    initial_call = call

    def call_args(self, ch):
        positional, named = [], []
        for arg in ch[:-1]:
            if arg is None:
                continue
            if isinstance(arg, _Part):
                name, value = arg.value
                if any(n == name for n, _ in named):
                    self.error(f"argument '{name}' is given twice", arg.span)
                named.append((name, value))
            elif named:
                self.error("a positional argument cannot follow a named argument", arg.span)
            else:
                positional.append(arg)
        return _Part("call_args", (tuple(positional), tuple(named)), self.span(ch))

    def reduction_args(self, ch):
        expr, indices, _ = ch
        comp = ast.Comprehension(expr, indices, span=self.span(ch[:1]))
        return _Part("call_args", ((comp,), ()), self.span(ch))

    def named_argument(self, ch):
        name, value = ch
        return _Part("named", (name.value, value), _token_span(self.file, name))

    def matrix(self, ch):
        return ast.MatrixLit(tuple(ch[1:-1]), span=self.span(ch))

    def paren(self, ch):
        """`(e)` is `e`, with a span that covers the parentheses too."""
        inner = ch[1]
        return dataclasses.replace(inner, span=self.span(ch)) if hasattr(inner, "span") else inner

    def expression_list(self, ch):
        return tuple(ch)

    def array(self, ch):
        return ast.ArrayLit(tuple(c for c in ch[1:-1] if c is not None), span=self.span(ch))

    def comprehension(self, ch):
        return ast.Comprehension(ch[1], ch[2], span=self.span(ch))

    def cref(self, ch):
        return ast.ComponentRef(tuple(ch), False, span=self.span(ch))

    def global_cref(self, ch):
        return ast.ComponentRef(tuple(ch), True, span=self.span(ch))

    def cref_part(self, ch):
        name, subs = ch
        if subs is None:
            return ast.RefPart(name.value, (), span=_token_span(self.file, name))
        return ast.RefPart(name.value, subs.value, span=self.span(ch))

    def array_subscripts(self, ch):
        return _Part("subscripts", tuple(ch[:-1]), self.span(ch))


_NO_PREFIXES = ast.Prefixes()
_TO_AST = _ToAst()


def _as_list(item):
    return item if isinstance(item, list) else [item]


def _protect(item):
    """Elements of a `protected` section: components and extends get protected=True."""
    return [replace(i, protected=True) if isinstance(i, (ast.Component, ast.Extends)) else i
            for i in _as_list(item)]


def _merge_annotations(annotations):
    """Several `annotation(...)` items of one class become one Modification."""
    if not annotations:
        return None
    if len(annotations) == 1:
        return annotations[0]
    args = tuple(a for ann in annotations for a in ann.arguments)
    return ast.Modification(args, None, span=annotations[0].span)
