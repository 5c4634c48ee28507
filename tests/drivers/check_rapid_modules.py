#!/usr/bin/python3
"""Static checks of the scanlink RAPID modules (drivers/abb/rapid/*.mod, *.sys) without a controller.

The modules cannot run here (no IRC5, no RobotStudio), so this checks what the RAPID reference makes
checkable by reading, each rule against a failure the first version of the modules had:

  string-literal    every string literal is at most 80 characters (RAPID's string limit).
  string-build      every string built with '+' is at most 80 characters in the worst case: a literal
                    counts its length, a CONST string its value's, NumToStr(x, d) 41 + d (a float32
                    written out in full), anything else of type string 80. (ERR_STRTOOLNG stopped INFO.)
  by-reference      parameters of the non-value types rawbytes, socketdev and clock are VAR or INOUT.
  socket-errors     every routine that makes a socket call (Socket...) has an ERROR handler that handles
                    every error: no ERRNO list after ERROR, no re-raising RAISE; no socket call inside
                    an ERROR handler (an error there would leave the handler).
  task-entry        main and every TRAP have such a catch-all ERROR handler, so no error stops a task.
  protocol          every message type of abb-link.md ("Messages") has its CONST with the document's
                    number; each request is handled (a CASE in SlHandle, listed in SlServedHere) by the
                    module that serves its port, and by no other; each controller-to-client message is
                    built (SlHeader) by the module of its port; the request payload sizes in
                    SlRequestSize, the one table every request is checked against, match the document.
  needs             every routine has a comment "Needs: ..." naming its RobotWare version, and option
                    616-1 when it makes socket calls itself, 623-1 when it uses WaitSyncTask, IPers or \\TaskName.

Usage: check_rapid_modules.py --protocol .../abb-link.md [RAPID_DIR]   (exit 0 clean, 1 violations, 2 usage)
"""

import argparse
import pathlib
import re
import sys

MAX_STRING = 80
NON_VALUE_TYPES = {"rawbytes", "socketdev", "clock"}
PORT_VALUES = {5000, 5001}


class Violation:
    def __init__(self, path, line, rule, message):
        self.path, self.line, self.rule, self.message = path, line, rule, message

    def __str__(self):
        return f"{self.path.name}:{self.line}: {self.rule}: {self.message}"


# --- lexing -------------------------------------------------------------------------------------------

TOKEN = re.compile(r'"(?:[^"]|"")*"|[A-Za-z_]\w*|\d+(?:\.\d*)?(?:[eE][+-]?\d+)?|:=|<>|<=|>=|\\|.', re.S)


def string_value(literal):
    """The characters a RAPID string literal holds: "" is one quote, \\\\ one backslash, \\XX one char."""
    body = literal[1:-1].replace('""', '"')
    return re.sub(r"\\\\|\\[0-9A-Fa-f]{2}", "x", body)


def strip_comment(line):
    """The line without its '!' comment (a '!' inside a string literal is text)."""
    in_string = False
    for index, char in enumerate(line):
        if char == '"':
            in_string = not in_string
        elif char == "!" and not in_string:
            return line[:index]
    return line


class Routine:
    def __init__(self, path, kind, name, header_line, params, comment):
        self.path, self.kind, self.name, self.header_line = path, kind, name, header_line
        self.params, self.comment = params, comment
        self.body = []          # (line number, code) before ERROR
        self.handler = None     # (line number, ERRNO list or None, [(line number, code)])

    def code(self, lines):
        return " ".join(code for _, code in lines)


class Module:
    def __init__(self, path):
        self.path = path
        self.lines = path.read_text(encoding="latin-1").splitlines()
        self.code = [strip_comment(line) for line in self.lines]
        self.routines = []
        self.consts = {}        # name -> (type, value text)
        self.parse()

    def parse(self):
        routine = None
        header = re.compile(r"^\s*(?:LOCAL\s+)?(PROC|FUNC\s+\w+|TRAP)\s+(\w+)\s*(.*)$", re.I)
        index = 0
        while index < len(self.lines):
            code = self.code[index]
            number = index + 1
            if routine is None:
                match = header.match(code)
                if match:
                    kind = match.group(1).split()[0].upper()
                    rest = match.group(3)
                    # Parameters may continue over several lines until the closing parenthesis.
                    while rest.count("(") > rest.count(")") and index + 1 < len(self.lines):
                        index += 1
                        rest += " " + self.code[index]
                    params = rest[rest.find("(") + 1:rest.rfind(")")] if "(" in rest else ""
                    comment = []
                    back = number - 2
                    while back >= 0 and self.lines[back].strip().startswith("!"):
                        comment.insert(0, self.lines[back].strip())
                        back -= 1
                    routine = Routine(self.path, kind, match.group(2), number, params, " ".join(comment))
                else:
                    const = re.match(r"^\s*(?:LOCAL\s+)?CONST\s+(\w+)\s+(\w+)\s*:=\s*(.*?);", code, re.I)
                    if const:
                        self.consts[const.group(2)] = (const.group(1).lower(), const.group(3).strip())
            else:
                stripped = code.strip()
                if re.match(r"^(ENDPROC|ENDFUNC|ENDTRAP)\b", stripped, re.I):
                    self.routines.append(routine)
                    routine = None
                elif re.match(r"^(UNDO|BACKWARD)\b", stripped, re.I):
                    routine.section = "other"
                else:
                    error = re.match(r"^ERROR\b\s*(?:\((.*)\))?\s*$", stripped, re.I)
                    if error and routine.handler is None:
                        errnos = [e.strip() for e in error.group(1).split(",")] if error.group(1) else None
                        routine.handler = (number, errnos, [])
                    elif getattr(routine, "section", None) == "other":
                        pass
                    elif routine.handler is not None:
                        routine.handler[2].append((number, code))
                    else:
                        routine.body.append((number, code))
            index += 1

    def statements(self):
        """(first line number, statement text) for every ';'-terminated statement, comments removed."""
        text, start = "", None
        for number, code in enumerate(self.code, 1):
            if not code.strip():
                continue
            if start is None:
                start = number
            text += " " + code
            while True:
                end = self.statement_end(text)
                if end < 0:
                    break
                yield start, text[:end]
                text = text[end + 1:]
                start = number if text.strip() else None
        # Routine headers and the like end without ';': they carry no string building.

    @staticmethod
    def statement_end(text):
        in_string = False
        for index, char in enumerate(text):
            if char == '"':
                in_string = not in_string
            elif char == ";" and not in_string:
                return index
        return -1


# --- rules --------------------------------------------------------------------------------------------

def check_string_literals(module, out):
    for number, code in enumerate(module.code, 1):
        for literal in re.findall(r'"(?:[^"]|"")*"', code):
            length = len(string_value(literal))
            if length > MAX_STRING:
                out.append(Violation(module.path, number, "string-literal",
                                     f"a string literal of {length} characters (RAPID's limit is {MAX_STRING})"))


STRING_FUNCTIONS = {"numtostr", "dnumtostr", "valtostr", "getsysinfo", "strpart", "strmap", "bytetostr",
                    "cdate", "ctime", "gettaskname", "argname", "robname", "getmecunitname", "texttabget",
                    "textget", "readstr", "strfmt"}


def operand_bound(tokens, module, all_consts):
    """(is a string, worst-case length) of one '+' operand given as its tokens."""
    first = tokens[0]
    if first.startswith('"'):
        return True, len(string_value(first))
    name = first.lower()
    if len(tokens) == 1 and first in all_consts:
        kind, value = all_consts[first]
        if kind == "string" and value.startswith('"'):
            return True, len(string_value(value))
        return kind == "string", MAX_STRING if kind == "string" else 0
    if name in ("numtostr", "dnumtostr"):
        decimals = re.findall(r",\s*(\d+)\s*\)", " ".join(tokens))
        return True, 41 + int(decimals[-1]) if decimals else MAX_STRING
    if name in STRING_FUNCTIONS:
        return True, MAX_STRING
    return False, MAX_STRING  # a variable or another function: a string one may hold 80


SEPARATORS = {",", ";", ":=", "=", "<>", "<", ">", "<=", ">=", "\\", ":"}
KEYWORDS = {"AND", "OR", "XOR", "NOT", "RETURN", "THEN", "IF", "ELSEIF", "WHILE", "DO", "TO", "FROM"}


def split_chains(tokens):
    """Yields every '+' chain (a list of operands, each a list of tokens), at every bracket depth."""
    chain, operand, depth, inner, inners = [], [], 0, [], []
    for token in tokens + [";"]:
        if token in "([{":
            depth += 1
            if depth == 1:
                inner = []
                operand.append(token)
                continue
        elif token in ")]}":
            depth -= 1
            if depth == 0:
                inners.append(inner)
                operand.append(token)
                continue
        if depth > 0:
            inner.append(token)
            operand.append(token)
        elif token == "+":
            chain.append(operand)
            operand = []
        elif token in SEPARATORS or token.upper() in KEYWORDS:
            if operand:
                chain.append(operand)
            if len(chain) > 1:
                yield chain
            chain, operand = [], []
        else:
            operand.append(token)
    for group in inners:
        yield from split_chains(group)


def check_string_building(module, out, all_consts):
    for number, statement in module.statements():
        tokens = [t for t in TOKEN.findall(statement) if not t.isspace()]
        for chain in split_chains(tokens):
            bounds = [operand_bound(operand, module, all_consts) for operand in chain if operand]
            if not any(is_string for is_string, _ in bounds):
                continue
            total = sum(length for _, length in bounds)
            if total > MAX_STRING:
                text = " + ".join(" ".join(operand)[:24] for operand in chain)
                out.append(Violation(module.path, number, "string-build",
                                     f"a string built to up to {total} characters (limit {MAX_STRING}): {text}"))


def check_by_reference(module, out):
    for routine in module.routines:
        for param in re.split(r"[,|]", routine.params):
            words = param.replace("\\", " ").split()
            if len(words) < 2:
                continue
            modes = [w.upper() for w in words[:-2]]
            kind = words[-2].lower()
            if kind in NON_VALUE_TYPES and not ({"VAR", "INOUT"} & set(modes)):
                out.append(Violation(module.path, routine.header_line, "by-reference",
                                     f"{routine.name}: parameter '{words[-1]}' of non-value type {kind} "
                                     f"passed as a plain input (must be VAR or INOUT)"))


SOCKET_CALL = re.compile(r"\bSocket[A-Z]\w*")
LITERAL = re.compile(r'"(?:[^"]|"")*"')


def socket_calls(code):
    """The socket instructions and functions named in code (string literals do not count)."""
    return SOCKET_CALL.findall(LITERAL.sub('""', code))


def catch_all(routine):
    """Why the routine's ERROR handler does not handle every error, or None when it does."""
    if routine.handler is None:
        return "has no ERROR handler"
    _, errnos, lines = routine.handler
    if errnos:
        return f"its ERROR handler handles only {', '.join(errnos)}"
    for number, code in lines:
        if re.match(r"^\s*RAISE\s*;", code, re.I):
            return f"its ERROR handler re-raises (RAISE at line {number})"
    return None


def check_socket_errors(module, out):
    for routine in module.routines:
        calls = sorted({m for _, code in routine.body for m in socket_calls(code)})
        if calls:
            why = catch_all(routine)
            if why:
                out.append(Violation(module.path, routine.header_line, "socket-errors",
                                     f"{routine.name} calls {', '.join(calls)} but {why}: a socket error "
                                     f"(ERR_SOCK_CLOSED, ERR_SOCK_TIMEOUT, ...) leaves it"))
        if routine.handler:
            for number, code in routine.handler[2]:
                for call in socket_calls(code):
                    out.append(Violation(module.path, number, "socket-errors",
                                         f"{routine.name}: {call} inside an ERROR handler (its error leaves "
                                         f"the handler)"))


def check_task_entries(module, out):
    for routine in module.routines:
        if routine.name.lower() == "main" or routine.kind == "TRAP":
            why = catch_all(routine)
            if why:
                out.append(Violation(module.path, routine.header_line, "task-entry",
                                     f"{routine.name} {why}: an error there stops the task"))


def check_needs(module, out):
    for routine in module.routines:
        needs = re.search(r"Needs:(.*)", routine.comment)
        if not needs or "RobotWare" not in needs.group(1):
            out.append(Violation(module.path, routine.header_line, "needs",
                                 f"{routine.name}: no 'Needs: RobotWare ...' comment above it"))
            continue
        text = needs.group(1)
        body = routine.code(routine.body) + " " + (routine.code(routine.handler[2]) if routine.handler else "")
        if socket_calls(body) and "616-1" not in text:
            out.append(Violation(module.path, routine.header_line, "needs",
                                 f"{routine.name} makes socket calls but its Needs comment omits 616-1"))
        if re.search(r"WaitSyncTask|IPers|\\\s*TaskName", body) and "623-1" not in text:
            out.append(Violation(module.path, routine.header_line, "needs",
                                 f"{routine.name} uses multitasking but its Needs comment omits 623-1"))


def parse_protocol(path):
    """{type number: (name, set of ports or None for controller->client, request payload size or None)}."""
    text = path.read_text(encoding="utf-8")
    section = text[text.index("## Messages"):]
    section = section[:section.index("\n## ", 4)] if "\n## " in section[4:] else section
    messages = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 5 or not cells[0].isdigit():
            continue
        number, name, ports_text, request = int(cells[0]), cells[1], cells[2], cells[3]
        ports = {int(p) for p in re.findall(r"\b\d{4}\b", ports_text)}
        to_client = "client" in ports_text
        size = re.search(r"\((\d+)\)", request)
        messages[number] = (name, ports, to_client, int(size.group(1)) if size else None)
    if not messages:
        raise ValueError(f"{path}: no message table under '## Messages'")
    return messages


def case_labels(routine):
    """The CASE labels (identifiers) in a routine's body, with the RETURN value that follows each."""
    labels = {}
    pending = []
    for _, code in routine.body:
        case = re.match(r"^\s*CASE\s+(.*?):\s*$", code, re.I)
        if case:
            pending = [label.strip() for label in case.group(1).split(",")]
            for label in pending:
                labels[label] = None
            continue
        value = re.match(r"^\s*RETURN\s+(-?\d+)\s*;", code, re.I)
        if value and pending:
            for label in pending:
                labels[label] = int(value.group(1))
            pending = []
    return labels


def module_port(module, all_consts):
    """The port this module listens on (5000/5001), from its SocketBind or SlTryListen call."""
    for _, statement in module.statements():
        if re.search(r"\b(SocketBind|SlTryListen)\b", statement):
            for name in re.findall(r"[A-Za-z_]\w*", statement):
                if name in all_consts and all_consts[name][1].isdigit() and \
                        int(all_consts[name][1]) in PORT_VALUES:
                    return int(all_consts[name][1])
            for number in re.findall(r"\b\d{4}\b", statement):
                if int(number) in PORT_VALUES:
                    return int(number)
    return None


def check_protocol(modules, messages, out, all_consts):
    anchor = modules[0].path
    for number, (name, ports, to_client, size) in sorted(messages.items()):
        const = "SL_" + name
        if const not in all_consts:
            out.append(Violation(anchor, 1, "protocol", f"no CONST {const} for message type {number}"))
        elif all_consts[const][1] != str(number):
            out.append(Violation(anchor, 1, "protocol",
                                 f"{const} is {all_consts[const][1]}, the document says {number}"))
    servers = {}
    for module in modules:
        port = module_port(module, all_consts)
        if port is not None:
            servers[port] = module
    for port in sorted(PORT_VALUES):
        if port not in servers:
            out.append(Violation(anchor, 1, "protocol", f"no module listens on port {port}"))
    for port, module in servers.items():
        routines = {r.name: r for r in module.routines}
        handled = set(case_labels(routines["SlHandle"])) if "SlHandle" in routines else set()
        served = set(case_labels(routines["SlServedHere"])) if "SlServedHere" in routines else None
        sends = " ".join(s for _, s in module.statements())
        for number, (name, ports, to_client, size) in sorted(messages.items()):
            const = "SL_" + name
            if port not in ports:
                if const in handled or (served is not None and const in served):
                    out.append(Violation(module.path, 1, "protocol",
                                         f"{name} is handled on port {port}, which the document does not "
                                         f"serve it on (it must be answered -2)"))
                continue
            if to_client:
                if not re.search(r"\bSlHeader\s+\w+\s*,\s*" + const + r"\b", sends):
                    out.append(Violation(module.path, 1, "protocol",
                                         f"{name} (controller to client, port {port}) is never built"))
                continue
            if const not in handled:
                out.append(Violation(module.path, 1, "protocol",
                                     f"request {name} is not handled on port {port} (no CASE {const} in "
                                     f"SlHandle)"))
            if served is not None and const not in served:
                out.append(Violation(module.path, 1, "protocol",
                                     f"request {name} is missing from SlServedHere on port {port}"))
        if served is None:
            out.append(Violation(module.path, 1, "protocol",
                                 f"port {port}: no SlServedHere (the types this port serves, checked "
                                 f"before the request status and size, abb-link.md's order)"))
    sizes = None
    for module in modules:
        for routine in module.routines:
            if routine.name == "SlRequestSize":
                sizes = (module, routine, case_labels(routine))
    if sizes is None:
        out.append(Violation(anchor, 1, "protocol",
                             "no SlRequestSize table: the request payload sizes are not checked in one place "
                             "against the document (STOP and STREAM_STOP went unchecked)"))
        return
    module, routine, table = sizes
    for number, (name, ports, to_client, size) in sorted(messages.items()):
        if to_client or size is None:
            continue
        const = "SL_" + name
        if table.get(const) != size:
            out.append(Violation(module.path, routine.header_line, "protocol",
                                 f"SlRequestSize gives {table.get(const)} for {name}, the document says {size}"))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("rapid_dir", nargs="?", type=pathlib.Path,
                        default=pathlib.Path(__file__).resolve().parents[2] / "drivers" / "abb" / "rapid")
    parser.add_argument("--protocol", type=pathlib.Path, required=True, help="abb-link.md")
    args = parser.parse_args()
    files = sorted(list(args.rapid_dir.glob("*.mod")) + list(args.rapid_dir.glob("*.sys")))
    if not files:
        print(f"no .mod/.sys files in {args.rapid_dir}", file=sys.stderr)
        return 2
    # The protocol documents live beside the repository (../shared/protocols); a checkout without them still
    # gets every other check, and says what it left out.
    have_protocol = args.protocol.is_file()
    if not have_protocol:
        print(f"protocol document not found: {args.protocol}: the message-type coverage is not checked",
              file=sys.stderr)
    modules = [Module(path) for path in files]
    all_consts = {}
    for module in modules:
        all_consts.update(module.consts)
    messages = parse_protocol(args.protocol) if have_protocol else []
    out = []
    for module in modules:
        check_string_literals(module, out)
        check_string_building(module, out, all_consts)
        check_by_reference(module, out)
        check_socket_errors(module, out)
        check_task_entries(module, out)
        check_needs(module, out)
    if have_protocol:
        check_protocol(modules, messages, out, all_consts)
    routines = sum(len(m.routines) for m in modules)
    for violation in out:
        print(violation)
    rules = sorted({v.rule for v in out})
    print(f"checked {len(files)} files, {routines} routines, {len(messages)} message types: "
          f"{len(out)} violations" + (f" ({', '.join(rules)})" if rules else ""))
    return 1 if out else 0


if __name__ == "__main__":
    sys.exit(main())
