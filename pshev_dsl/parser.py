"""The parser: .pshev text -> `ast.StoredDefinition`, with syntax errors as `ParseError`s.

The lark LALR parser is built once per process from grammar.lark (its tables are cached on
disk by lark, so a new process only loads them).  `_ToAst` turns lark's tree into the frozen
dataclasses of `ast.py`, each with its span; `syntax_errors.py` phrases lark's errors for people.
No lark exception escapes from `parse_text` or `parse_file`.
"""
from __future__ import annotations

from pathlib import Path

from . import ast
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
    "constrainedby": "'constrainedby' is not supported by pshev",
    "enumeration": "enumeration types are not supported by pshev (use Integer constants)",
    "external": "external functions are not supported by pshev",
    "pure": "'pure' function prefixes are not supported by pshev",
    "impure": "'impure' function prefixes are not supported by pshev",
}


def parse_text(text: str, file: str = "<string>") -> ast.StoredDefinition:
    """Parse the text of a .pshev file; raises ParseError for any syntax error."""
    register_source(file, text)
    from lark.exceptions import LarkError, VisitError

    parser = _parser()
    try:
        tree = parser.parse(text)
    except _LexProblem as p:
        raise ParseError(p.message, p.span(file)) from None
    except LarkError as e:
        raise _phrase_lark_error(e, text, file) from None
    try:
        return _ToAst(file).transform(tree)
    except VisitError as e:
        if isinstance(e.orig_exc, ParseError):
            raise e.orig_exc from None
        raise


def parse_file(path) -> ast.StoredDefinition:
    """Read and parse a file (UTF-8); a file that cannot be read is a UsageError."""
    name = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise UsageError(f"cannot read '{name}': {e.strerror or e}") from None
    except UnicodeDecodeError as e:
        raise ParseError(f"'{name}' is not UTF-8 text ({e.reason} at byte {e.start})",
                         Span(name, 1, 1)) from None
    return parse_text(text, name)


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
                       lexer="contextual", propagate_positions=True, maybe_placeholders=True,
                       cache=True, postlex=_TRACKER,
                       # NAME must come last: lark 1.3 chains a user callback after its
                       # keyword check with a closure over the loop variable.
                       lexer_callbacks={"UNTERMINATED_COMMENT": _unterminated_comment,
                                        "NAME": _reserve})
        _KEYWORD_TYPES.update(_keyword_types(_PARSER))
        _DISPLAY.update(_terminal_display(_PARSER))
    return _PARSER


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
    """Lexer callback: a NAME spelling a keyword is that keyword (keywords are reserved)."""
    kind = _KEYWORD_TYPES.get(token.value)
    if kind is not None:
        return token.update(type=kind)
    if token.value in UNSUPPORTED_KEYWORDS:
        raise _LexProblem(token, UNSUPPORTED_KEYWORDS[token.value])
    return token


def _unterminated_comment(token):
    raise _LexProblem(token, "unterminated comment: this '/*' has no closing '*/'", width=2)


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
        self.expected = {t for t in (e.expected or ()) if t not in _IGNORED}
        ip = getattr(e, "interactive_parser", None)
        self.stack = list(ip.parser_state.value_stack) if ip is not None else []
        cur, prev = _TRACKER.current, _TRACKER.previous
        same = cur is not None and getattr(cur, "start_pos", None) == self.tok.start_pos \
            and self.tok.type != "$END"
        self.prev = prev if same else cur

    # ---------------------------------------------------------- the message
    def error(self) -> ParseError:
        for rule in (self.end_mismatch, self.reserved_word, self.equation_among_elements,
                     self.missing_semicolon, self.end_of_file):
            found = rule()
            if found is not None:
                message, span = found
                return ParseError(message, span, notes=self.notes())
        return ParseError(self.generic(), self.tok_span(), notes=self.notes())

    def generic(self) -> str:
        wanted = self.summary()
        if wanted:
            return f"expected {wanted}, found {self.found()}"
        return f"unexpected {self.found()}"

    def reserved_word(self):
        if self.tok.value not in KEYWORDS or "NAME" not in self.expected:
            return None
        if "NUMBER" in self.expected:  # an expression may start here: not a name slot
            return None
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
            text = tok.value if len(tok.value) <= 24 else tok.value[:20] + '..."'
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
                    name = v.children[0].value
            if name is None:
                return None
            return f"the declaration of '{name}'"
        return None

    def source_of(self, items) -> str:
        start = _start_pos(items[0])
        if start is None or self.prev is None:
            return ""
        code = " ".join(self.text[start:self.prev.end_pos].split())
        return code if len(code) <= 40 else code[:37] + "..."

    def open_class(self):
        """(kind, name, line) of the innermost class whose 'end' has not been read yet."""
        for i in range(len(self.stack) - 2, -1, -1):
            v = self.stack[i]
            if _kind(v) == "class_kind" and _kind(self.stack[i + 1]) == "NAME":
                kind = " ".join(t.value for t in v.children)
                return kind, self.stack[i + 1].value, self.stack[i + 1].line
        return None


def _kind(v) -> str:
    """The token type or the rule name of a value on lark's stack."""
    return getattr(v, "type", None) or getattr(v, "data", None) or ""


def _is_boundary(v) -> bool:
    k = _kind(v)
    return k in _BOUNDARY_TOKENS or k == "class_kind" or k.startswith("__")


def _start_pos(v):
    if hasattr(v, "start_pos") and not hasattr(v, "meta"):
        return v.start_pos
    meta = getattr(v, "meta", None)
    if meta is None or getattr(meta, "empty", True):
        return None
    return meta.start_pos


# ------------------------------------------------------------------ tree -> AST
_PREFIX_RANK = {"redeclare": 0, "final": 1, "inner": 2, "outer": 3, "replaceable": 4,
                "encapsulated": 5, "partial": 6, "flow": 7, "stream": 7, "discrete": 8,
                "parameter": 8, "constant": 8, "input": 9, "output": 9}
_TYPE_PREFIXES = {"flow", "stream", "discrete", "parameter", "constant", "input", "output"}
_UNARY = {"-": "-", "+": "+", ".-": "-", ".+": "+", "not": "not"}
_ESCAPES = {"'": "'", '"': '"', "?": "?", "\\": "\\", "a": "\a", "b": "\b", "f": "\f",
            "n": "\n", "r": "\r", "t": "\t", "v": "\v"}


class _Section:
    """What a section of a class body contributes (before it becomes a ClassDef)."""

    def __init__(self, kind, items, protected=False, initial=False, meta=None):
        self.kind, self.items, self.protected, self.initial = kind, items, protected, initial
        self.meta = meta


class _LongBody:
    def __init__(self, name, description, sections, end_name):
        self.name, self.description, self.sections, self.end_name = (name, description,
                                                                     sections, end_name)


class _ShortBody:
    def __init__(self, name, prefixes, type_name, dims, modification, comment):
        self.name, self.prefixes, self.type_name = name, prefixes, type_name
        self.dims, self.modification, self.comment = dims, modification, comment


class _Comment:
    def __init__(self, description="", annotation=None):
        self.description, self.annotation = description, annotation


def _build_transformer():
    from lark import Transformer, v_args

    @v_args(meta=True)
    class ToAst(Transformer):
        """lark tree -> ast dataclasses; every method receives (meta, children)."""

        def __init__(self, file):
            super().__init__(visit_tokens=False)
            self.file = file

        # ---------------------------------------------------------- helpers
        def span(self, meta) -> Span | None:
            if getattr(meta, "empty", True):
                return None
            return Span(self.file, meta.line, meta.column, meta.end_line, meta.end_column)

        def tspan(self, tok) -> Span:
            return _token_span(self.file, tok)

        def error(self, message, tok_or_span):
            span = tok_or_span if isinstance(tok_or_span, Span) else self.tspan(tok_or_span)
            raise ParseError(message, span)

        # ---------------------------------------------------------- stored definition
        def start(self, meta, ch):
            within = None
            classes = []
            for c in ch:
                if isinstance(c, tuple) and c and c[0] == "within":
                    within = c[1]
                else:
                    classes.append(c)
            return ast.StoredDefinition(tuple(classes), within, self.file, self.span(meta))

        def within_clause(self, meta, ch):
            return ("within", ch[0])

        def stored_class(self, meta, ch):
            prefixes, cls = ch
            return self.apply_class_prefixes(prefixes, cls, allowed={"final", "encapsulated",
                                                                     "partial"})

        def element_class(self, meta, ch):
            prefixes, cls = ch
            return self.apply_class_prefixes(prefixes, cls, allowed={"final", "encapsulated",
                                                                     "partial"})

        def apply_class_prefixes(self, prefixes, cls, allowed):
            words = self.check_order(prefixes)
            for tok in prefixes:
                if tok.value in _TYPE_PREFIXES:
                    self.error(f"'{tok.value}' applies to components, not to classes", tok)
                if tok.value not in allowed:
                    self.error(f"'{tok.value}' classes are not supported by pshev", tok)
            from dataclasses import replace
            return replace(cls, final="final" in words, partial="partial" in words,
                           encapsulated="encapsulated" in words)

        # ---------------------------------------------------------- prefixes
        def prefixes(self, meta, ch):
            return list(ch)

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
                    after = next(t.value for r, t in seen.items() if r == last)
                    self.error(f"'{tok.value}' must come before '{after}'", tok)
                seen[rank] = tok
                last = rank
            return {t.value for t in tokens}

        def component_prefixes(self, tokens, allowed=None) -> ast.Prefixes:
            words = self.check_order(tokens)
            for tok in tokens:
                if tok.value in ("encapsulated", "partial"):
                    self.error(f"'{tok.value}' applies to classes, not to components", tok)
                if allowed is not None and tok.value not in allowed:
                    self.error(f"'{tok.value}' is not allowed here", tok)
            variability = next((w for w in ("parameter", "constant", "discrete") if w in words),
                               "")
            causality = next((w for w in ("input", "output") if w in words), "")
            return ast.Prefixes(variability=variability, causality=causality,
                                flow="flow" in words, stream="stream" in words,
                                final="final" in words, inner="inner" in words,
                                outer="outer" in words, replaceable="replaceable" in words,
                                redeclare="redeclare" in words)

        # ---------------------------------------------------------- classes
        def class_kind(self, meta, ch):
            return ch  # the keyword tokens

        def class_definition(self, meta, ch):
            kind_tokens, body = ch
            kind = kind_tokens[-1].value
            expandable = kind_tokens[0].value == "expandable"
            if isinstance(body, _ShortBody):
                return self.short_class_def(meta, kind, expandable, body)
            return self.long_class_def(meta, kind, kind_tokens, expandable, body)

        def long_class_def(self, meta, kind, kind_tokens, expandable, body):
            name = body.name.value
            if body.end_name.value != name:
                self.error(f"'end {body.end_name.value}' does not match "
                           f"'{' '.join(t.value for t in kind_tokens)} {name}'", body.end_name)
            elements, equations, initial_eqs, algorithms, annotations = [], [], [], [], []
            for sec in body.sections:
                for item in sec.items:
                    if isinstance(item, ast.Modification):
                        annotations.append(item)
                    elif sec.kind == "elements":
                        elements.extend(self.mark_protected(item, sec.protected))
                    elif sec.kind == "equations":
                        (initial_eqs if sec.initial else equations).append(item)
                if sec.kind == "algorithm":
                    statements = tuple(i for i in sec.items if not isinstance(i, ast.Modification))
                    algorithms.append(ast.Algorithm(statements, sec.initial, self.span(sec.meta)))
            return ast.ClassDef(name=name, kind=kind, elements=tuple(elements),
                                equations=tuple(equations), initial_equations=tuple(initial_eqs),
                                algorithms=tuple(algorithms), expandable=expandable,
                                description=body.description or "",
                                annotation=_merge_annotations(annotations),
                                span=self.span(meta))

        def mark_protected(self, item, protected):
            from dataclasses import replace
            items = item if isinstance(item, list) else [item]
            if not protected:
                return items
            return [replace(i, protected=True) if isinstance(i, (ast.Component, ast.Extends))
                    else i for i in items]

        def short_class_def(self, meta, kind, expandable, body):
            prefixes = self.component_prefixes(body.prefixes, allowed=_TYPE_PREFIXES)
            base = ast.Extends(body.type_name, body.modification, span=body.type_name.span)
            return ast.ClassDef(name=body.name.value, kind=kind, elements=(base,),
                                expandable=expandable, description=body.comment.description,
                                annotation=body.comment.annotation, short_prefixes=prefixes,
                                short_dims=body.dims, span=self.span(meta))

        def long_class(self, meta, ch):
            name, description, composition, end_name = ch
            return _LongBody(name, description, composition, end_name)

        def short_class(self, meta, ch):
            name, prefixes, type_name, dims, cmod, comment = ch
            mod = cmod if cmod is not None else None
            return _ShortBody(name, prefixes, type_name, tuple(dims or ()), mod, comment)

        def composition(self, meta, ch):
            return list(ch)

        def element_list(self, meta, ch):
            return _Section("elements", list(ch), meta=meta)

        def public_section(self, meta, ch):
            return ch[0]

        def protected_section(self, meta, ch):
            sec = ch[0]
            sec.protected = True
            return sec

        def equation_section(self, meta, ch):
            initial = ch[0].type == "INITIAL_EQUATION"
            return _Section("equations", list(ch[1:]), initial=initial, meta=meta)

        def algorithm_section(self, meta, ch):
            initial = ch[0].type == "INITIAL_ALGORITHM"
            return _Section("algorithm", list(ch[1:]), initial=initial, meta=meta)

        # ---------------------------------------------------------- imports and extends
        def import_alias(self, meta, ch):
            alias, name, _ = ch
            return ast.Import(name, alias=alias.value, span=self.span(meta))

        def import_plain(self, meta, ch):
            return ast.Import(ch[0], span=self.span(meta))

        def import_wildcard(self, meta, ch):
            return ast.Import(ch[0], wildcard=True, span=self.span(meta))

        def import_names(self, meta, ch):
            names = tuple(t.value for t in ch[1:-1])
            return ast.Import(ch[0], names=names, span=self.span(meta))

        def extends_clause(self, meta, ch):
            name, cmod, _annotation = ch
            return ast.Extends(name, cmod, span=self.span(meta))

        def name(self, meta, ch):
            if len(ch) == 1:
                return ch[0].value
            return f"{ch[0]}.{ch[1].value}"

        def type_specifier(self, meta, ch):
            return self.type_ref(meta, ch[0], False)

        def global_type_specifier(self, meta, ch):
            return self.type_ref(meta, ch[0], True)

        def type_ref(self, meta, dotted, global_):
            parts = tuple(ast.RefPart(p) for p in dotted.split("."))
            return ast.ComponentRef(parts, global_, span=self.span(meta))

        # ---------------------------------------------------------- components
        def component_clause(self, meta, ch):
            prefixes = self.component_prefixes(ch[0])
            type_name, type_dims = ch[1], tuple(ch[2] or ())
            out = []
            for decl in ch[3:]:
                name, dims, mod, cond, comment, span = decl
                out.append(ast.Component(name=name, type_name=type_name, prefixes=prefixes,
                                         dims=type_dims + dims, modification=mod,
                                         condition=cond, description=comment.description,
                                         annotation=comment.annotation, span=span))
            return out

        def component_declaration(self, meta, ch):
            name, dims, mod, cond, comment = ch
            span = self.tspan(name)
            return (name.value, tuple(dims or ()), mod, cond, comment, span)

        def condition(self, meta, ch):
            return ch[0]

        # ---------------------------------------------------------- modifications
        def modification(self, meta, ch):
            cmod, value = ch
            return ast.Modification(cmod.arguments, value, span=self.span(meta))

        def binding(self, meta, ch):
            return ast.Modification((), ch[0], span=self.span(meta))

        def class_modification(self, meta, ch):
            args = tuple(c for c in ch if c is not None)
            return ast.Modification(args, None, span=self.span(meta))

        def element_modification(self, meta, ch):
            each, final, name, mod, description = ch
            return ast.ElementModification(name, mod, each=each is not None,
                                           final=final is not None,
                                           description=description or "",
                                           span=self.span(meta))

        def element_redeclaration(self, meta, ch):
            each, prefix_toks, type_name, type_dims, name, dims, mod, comment = ch
            prefixes = self.component_prefixes(prefix_toks, allowed=_TYPE_PREFIXES | {"final"})
            comp = ast.Component(name=name.value, type_name=type_name,
                                 prefixes=_with_redeclare(prefixes),
                                 dims=tuple(type_dims or ()) + tuple(dims or ()),
                                 modification=mod, description=comment.description,
                                 annotation=comment.annotation, span=self.tspan(name))
            return ast.Redeclaration(comp, each=each is not None, final=prefixes.final,
                                     span=self.span(meta))

        def annotation(self, meta, ch):
            mod = ch[0]
            return ast.Modification(mod.arguments, None, span=self.span(meta))

        def comment(self, meta, ch):
            description, annotation = ch
            return _Comment(description or "", annotation)

        def description(self, meta, ch):
            return "".join(self.string_value(t) for t in ch)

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
                    line = tok.line + raw[:i].count("\n")
                    col = (i - raw.rfind("\n", 0, i)) if "\n" in raw[:i] else tok.column + 1 + i
                    self.error(f"unknown escape sequence '\\{esc}' in a string "
                               "(known: \\\" \\' \\\\ \\n \\t \\r \\a \\b \\f \\v \\?)",
                               Span(self.file, line, col, line, col + 2))
                out.append(_ESCAPES[esc])
                i += 2
            return "".join(out)

        # ---------------------------------------------------------- equations
        def equation(self, meta, ch):
            return ch[0]

        def eq_simple(self, meta, ch):
            lhs, rhs = ch
            if rhs is not None:
                return ast.EqSimple(lhs, rhs, span=self.span(meta))
            if isinstance(lhs, ast.Call):
                return ast.EqCall(lhs, span=self.span(meta))
            self.error("this equation has no '=' (only a function call such as assert(...) "
                       "may stand alone)", lhs.span or self.span(meta))

        def eq_block(self, meta, ch):
            return tuple(ch)

        def if_equation(self, meta, ch):
            branches, else_ = self.if_parts(ch)
            return ast.EqIf(branches, else_, span=self.span(meta))

        def if_parts(self, ch):
            branches = [(ch[0], ch[1])]
            branches.extend(ch[2:-1])
            else_ = ch[-1] if ch[-1] is not None else ()
            return tuple(branches), else_

        def elseif_equation(self, meta, ch):
            return (ch[0], ch[1])

        elsewhen_equation = elseif_equation
        elseif_statement = elseif_equation
        elsewhen_statement = elseif_equation
        elseif_expression = elseif_equation

        def for_equation(self, meta, ch):
            return ast.EqFor(ch[0], ch[1], span=self.span(meta))

        def connect_clause(self, meta, ch):
            return ast.EqConnect(ch[0], ch[1], span=self.span(meta))

        def when_equation(self, meta, ch):
            branches = ((ch[0], ch[1]),) + tuple(ch[2:])
            return ast.EqWhen(branches, span=self.span(meta))

        def for_indices(self, meta, ch):
            return tuple(ch)

        def for_index(self, meta, ch):
            return (ch[0].value, ch[1])

        # ---------------------------------------------------------- statements
        def statement(self, meta, ch):
            return ch[0]

        def st_assign(self, meta, ch):
            return ast.StAssign(ch[0], ch[1], span=self.span(meta))

        def st_call(self, meta, ch):
            call = self.make_call(meta, ch[0], ch[1])
            return ast.StCall(call, span=self.span(meta))

        def st_tuple_assign(self, meta, ch):
            *targets, func, args = ch
            call = self.make_call(meta, func, args, span=Span(self.file, func.span.line,
                                                              func.span.col, meta.end_line,
                                                              meta.end_column))
            return ast.StTupleAssign(tuple(targets), call, span=self.span(meta))

        def st_break(self, meta, ch):
            return ast.StBreak(span=self.span(meta))

        def st_return(self, meta, ch):
            return ast.StReturn(span=self.span(meta))

        def st_block(self, meta, ch):
            return tuple(ch)

        def if_statement(self, meta, ch):
            branches, else_ = self.if_parts(ch)
            return ast.StIf(branches, else_, span=self.span(meta))

        def for_statement(self, meta, ch):
            return ast.StFor(ch[0], ch[1], span=self.span(meta))

        def while_statement(self, meta, ch):
            return ast.StWhile(ch[0], ch[1], span=self.span(meta))

        def when_statement(self, meta, ch):
            branches = ((ch[0], ch[1]),) + tuple(ch[2:])
            return ast.StWhen(branches, span=self.span(meta))

        # ---------------------------------------------------------- expressions
        def if_expression(self, meta, ch):
            branches = ((ch[0], ch[1]),) + tuple(ch[2:-1])
            return ast.IfExpr(branches, ch[-1], span=self.span(meta))

        def range(self, meta, ch):
            return ast.Range(ch[0], None, ch[1], span=self.span(meta))

        def range3(self, meta, ch):
            return ast.Range(ch[0], ch[1], ch[2], span=self.span(meta))

        def binary(self, meta, ch):
            left, op, right = ch
            return ast.BinaryOp(op.value, left, right, span=self.span(meta))

        def unary(self, meta, ch):
            op, operand = ch
            return ast.UnaryOp(_UNARY[op.value], operand, span=self.span(meta))

        def number(self, meta, ch):
            text = ch[0].value
            value = int(text) if text.isdigit() else float(text)
            return ast.Number(value, span=self.span(meta))

        def string(self, meta, ch):
            return ast.String(self.string_value(ch[0]), span=self.span(meta))

        def true(self, meta, ch):
            return ast.Boolean(True, span=self.span(meta))

        def false(self, meta, ch):
            return ast.Boolean(False, span=self.span(meta))

        def end(self, meta, ch):
            return ast.End(span=self.span(meta))

        def colon(self, meta, ch):
            return ast.Colon(span=self.span(meta))

        def call(self, meta, ch):
            return self.make_call(meta, ch[0], ch[1])

        def der_call(self, meta, ch):
            return self.builtin_call(meta, "der", ch[0])

        def initial_call(self, meta, ch):
            return self.builtin_call(meta, "initial", ch[0])

        def builtin_call(self, meta, name, args):
            word = Span(self.file, meta.line, meta.column, meta.line, meta.column + len(name))
            func = ast.ComponentRef((ast.RefPart(name, span=word),), span=word)
            return self.make_call(meta, func, args)

        def make_call(self, meta, func, args, span=None):
            positional, named = args
            return ast.Call(func, positional, named, span=span or self.span(meta))

        def call_args(self, meta, ch):
            positional, named = [], []
            for arg in ch:
                if arg is None:
                    continue
                if isinstance(arg, tuple):
                    if any(n == arg[0] for n, _ in named):
                        self.error(f"argument '{arg[0]}' is given twice", arg[2])
                    named.append(arg[:2])
                elif named:
                    self.error("a positional argument cannot follow a named argument",
                               arg.span or self.span(meta))
                else:
                    positional.append(arg)
            return (tuple(positional), tuple(named))

        def reduction_args(self, meta, ch):
            expr, indices = ch
            span = self.span(meta)
            return ((ast.Comprehension(expr, indices, span=span),), ())

        def named_argument(self, meta, ch):
            name, value = ch
            return (name.value, value, self.tspan(name))

        def matrix(self, meta, ch):
            return ast.MatrixLit(tuple(ch), span=self.span(meta))

        def expression_list(self, meta, ch):
            return tuple(ch)

        def array(self, meta, ch):
            return ast.ArrayLit(tuple(ch), span=self.span(meta))

        def comprehension(self, meta, ch):
            return ast.Comprehension(ch[0], ch[1], span=self.span(meta))

        def cref(self, meta, ch):
            return ast.ComponentRef(tuple(ch), False, span=self.span(meta))

        def global_cref(self, meta, ch):
            return ast.ComponentRef(tuple(ch), True, span=self.span(meta))

        def cref_part(self, meta, ch):
            name, subs = ch
            return ast.RefPart(name.value, tuple(subs or ()), span=self.span(meta))

        def array_subscripts(self, meta, ch):
            return tuple(ch)

    return ToAst


def _with_redeclare(prefixes: ast.Prefixes) -> ast.Prefixes:
    from dataclasses import replace
    return replace(prefixes, redeclare=True)


def _merge_annotations(annotations):
    """Several `annotation(...)` items of one class become one Modification."""
    if not annotations:
        return None
    if len(annotations) == 1:
        return annotations[0]
    args = tuple(a for ann in annotations for a in ann.arguments)
    return ast.Modification(args, None, span=annotations[0].span)


class _LazyToAst:
    """Build the transformer class on first use, so importing parser.py stays cheap."""

    cls = None

    def __call__(self, file):
        if _LazyToAst.cls is None:
            _LazyToAst.cls = _build_transformer()
        return _LazyToAst.cls(file)


_ToAst = _LazyToAst()
