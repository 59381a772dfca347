#!/usr/bin/env python3
"""Check the project rule "no import circle among the modules of any crate".

Why: modules in a circle cannot be understood, tested or moved one without the others,
and a circle usually marks a layer that leaks (a store calling back into the HTTP layer).

For every crate of the workspace (root Cargo.toml `members`; src/lib.rs, src/main.rs,
src/bin/*) the module tree is built by following `mod x;` from the crate root (x.rs or
x/mod.rs, `#[path = "..."]` honoured, `include!`d files read as part of their module).
Module A -> module B when A's code holds a path resolving to B or to an item of B:
`crate::..`, `super::..`, `self::..`, or a relative path whose first segment is a child
module declared in A (any other first segment is an external crate or a local item).
Use trees are expanded (`use crate::a::{b::C, d}`), a path resolves to its longest
prefix naming a module, self-edges are dropped. Comments (doc comments too), string and
char literals are blanked first, so doc links and text do not count; macro bodies and
attribute arguments are code and do count. Items under `#[cfg(test)]` (`mod tests {..}`,
`#[path = "x_tests.rs"] mod tests;`) are skipped: tests may import anything. Inline
`mod x {..}` blocks resolve paths as Rust does (`super::` inside one is the file's
module) but count as part of their file's module.

Each strongly connected component of more than one module (Tarjan) is printed with, for
every edge inside it, the file:line of a path creating it (all of them with --all), and
the exit status is 1; otherwise one summary line, exit status 0.

Usage: check_module_cycles.py [--root PATH | PATH] [--all]   (--all: every location)
"""
import argparse
import re
import sys
from pathlib import Path

LEXEME = re.compile(r'//[^\n]*|/\*|"|(?<![\w#])[bc]?r#*"|(?<![\w])b?\'(?:\\(?:u\{[0-9a-fA-F]*\}|x..|.)|[^\\\n])\'')
TOKEN = re.compile(r'r#[A-Za-z_]\w*|\$?[A-Za-z_]\w*|"\d+"|\d\w*|::|\S')
ITEM_KEYWORDS = set('mod fn use impl struct enum union const static type trait macro_rules extern async unsafe'.split())


def blank(src):
    """Drop comments, replace each string literal by `"N"` (N indexes the returned list
    of contents) and each char literal by `' '`, keeping every newline for line numbers."""
    out, strings, i = [], [], 0
    while True:
        m = LEXEME.search(src, i)
        if not m:
            out.append(src[i:])
            return ''.join(out), strings
        out.append(src[i:m.start()])
        lex, j = m.group(), m.end()
        if lex == '/*':                       # block comments nest in Rust
            depth = 1
            for mm in re.finditer(r'/\*|\*/', src[j:]):
                depth += 1 if mm.group() == '/*' else -1
                if not depth:
                    break
            j = j + mm.end() if not depth else len(src)
            out.append('\n' * src.count('\n', m.start(), j))
        elif lex.endswith("'"):                # char literal (not a lifetime)
            out.append("' '")
        elif not lex.startswith('//'):
            if 'r' in lex:                      # raw string: ends at `"` + same number of `#`
                end = src.find('"' + '#' * lex.count('#'), j)
                end = len(src) if end < 0 else end
                body, j = src[j:end], end + 1 + lex.count('#')
            else:
                k = j
                while k < len(src) and src[k] != '"':
                    k += 2 if src[k] == '\\' else 1
                body, j = src[j:k], k + 1
            out.append(f'"{len(strings)}"' + '\n' * body.count('\n'))
            strings.append(body)
        i = j


def test_only(pred):
    """Whether a cfg predicate (spaces removed) can hold only in test builds."""
    if not (pred.startswith('all(') and pred.endswith(')')):
        return pred == 'test'
    args, depth = [''], 0
    for ch in pred[4:-1]:
        depth += (ch == '(') - (ch == ')')
        args += [''] if ch == ',' and depth == 0 else []
        args[-1] += '' if ch == ',' and depth == 0 else ch
    return any(test_only(a) for a in args)


class Crate:
    def __init__(self, name, root_file):
        self.name, self.src = name, root_file.parent
        self.owner = {}          # module path (tuple) -> path of the file module holding it
        self.files = {}          # file module path -> file
        self.refs = []           # (logical module, owner, file, (line, leaf line), segments, call)
        self.load(root_file, (), root_file.parent)

    def load(self, file, mpath, child_dir):
        self.owner[mpath], self.files[mpath] = mpath, file
        self.walk_file(file, mpath, mpath, child_dir)

    def walk_file(self, file, logical, owner, child_dir):
        code, strings = blank(file.read_text(encoding='utf-8', errors='replace'))
        toks, line = [], 1
        for m in TOKEN.finditer(code):
            line += code.count('\n', toks[-1][2] if toks else 0, m.start())
            toks.append((m.group().removeprefix('r#'), line, m.start()))
        match, stack = {}, []
        for k, (t, _, _) in enumerate(toks):
            if t in '([{':
                stack.append(k)
            elif t in ')]}' and stack:
                match[stack.pop()] = k
        ctx = dict(file=file, toks=[t for t, _, _ in toks], lines=[l for _, l, _ in toks],
                   match=match, strings=strings, owner=owner)
        self.walk(ctx, 0, len(toks), logical, child_dir, inline=False)

    def walk(self, c, i, end, logical, child_dir, inline):
        toks, match = c['toks'], c['match']
        tok = lambda k: toks[k] if k < end else ''
        attrs = []
        while i < end:
            t = toks[i]
            if t == '#' and (tok(i + 1) == '[' or tok(i + 1) == '!' and tok(i + 2) == '['):
                inner = tok(i + 1) == '!'
                j = match.get(i + 1 + inner, end)
                attr = ''.join(toks[i + 2 + inner:j])
                if inner and attr.startswith('cfg(') and test_only(attr[4:-1]):
                    return                                  # #![cfg(test)]: the whole module
                attrs.append(attr)
                self.walk(c, i + 2 + inner, j, logical, child_dir, inline)  # paths in attributes
                i = j + 1
                continue
            k = i + 1 if t == 'pub' else i
            if t == 'pub' and tok(k) == '(':
                k = match.get(k, end) + 1
            if any(a.startswith('cfg(') and test_only(a[4:-1]) for a in attrs) \
                    and tok(k) in ITEM_KEYWORDS:
                while k < end and toks[k] not in ';{':      # skip the test-only item
                    k = match.get(k, k) + 1 if toks[k] in '([' else k + 1
                i, attrs = (match.get(k, end) if tok(k) == '{' else k) + 1, []
                continue
            if tok(k) == 'mod' and re.fullmatch(r'\w+', tok(k + 1)) and tok(k + 2) in (';', '{'):
                sub = logical + (tok(k + 1),)
                if tok(k + 2) == '{':
                    self.owner[sub] = c['owner']
                    j = match.get(k + 2, end)
                    self.walk(c, k + 3, j, sub, child_dir / sub[-1], inline=True)
                    i = j + 1
                else:
                    self.declare(c, sub, child_dir, attrs, inline)
                    i = k + 3
                attrs = []
                continue
            attrs = []
            if t == 'include' and tok(i + 1) == '!' and tok(i + 2) == '(' \
                    and re.fullmatch(r'"\d+"', tok(i + 3)):
                inc = c['file'].parent / c['strings'][int(toks[i + 3][1:-1])]
                if inc.is_file():
                    self.walk_file(inc, logical, c['owner'], child_dir)
                i += 4
                continue
            prev = toks[i - 1] if i else ''
            in_vis = prev == 'in' and i >= 3 and toks[i - 2] == '(' and toks[i - 3] == 'pub'
            if re.fullmatch(r'\$?[A-Za-z_]\w*', t) and tok(i + 1) == '::' \
                    and prev not in ('::', '.') and not in_vis:
                start = c['lines'][i]
                paths, i = self.use_tree(c, i, end, [])
                for segs, line, call in paths:
                    self.refs.append((logical, c['owner'], c['file'], (start, line), segs, call))
                continue
            i += 1

    def declare(self, c, sub, child_dir, attrs, inline):
        path_attr = next((a for a in attrs if re.fullmatch(r'path="\d+"', a)), None)
        if path_attr:
            rel = c['strings'][int(path_attr[6:-1])]
            candidates = [(child_dir if inline else c['file'].parent) / rel]
        else:
            candidates = [child_dir / f'{sub[-1]}.rs', child_dir / sub[-1] / 'mod.rs']
        f = next((f for f in candidates if f.is_file()), None)
        if f is None:
            print(f'warning: {c["file"]}: no file for module {sub[-1]}', file=sys.stderr)
            return
        mod_rs = f.name == 'mod.rs' or path_attr
        self.load(f, sub, f.parent if mod_rs else f.with_suffix(''))

    def use_tree(self, c, i, end, prefix):
        """Parse a path or use tree at token i; return ([(segments, line, call)], next i)."""
        toks, segs, line = c['toks'], list(prefix), c['lines'][min(i, end - 1)]
        tok = lambda k: toks[k] if k < end else ''
        while re.fullmatch(r'\$?[A-Za-z_]\w*', tok(i)):
            segs.append(toks[i])
            line, i = c['lines'][i], i + 1
            if tok(i) != '::':
                break
            i += 1
            if tok(i) == '{':
                j, k, out = c['match'].get(i, end), i + 1, []
                while k < j:
                    sub, k = self.use_tree(c, k, j, segs)
                    out += sub
                    while k < j and toks[k] != ',':
                        k += 1
                    k += 1
                return out, j + 1
        return [(segs, line, tok(i) in ('(', '!'))], i

    def resolve(self, logical, segs, call):
        first, rest = segs[0], segs[1:]
        if first in ('crate', '$crate'):
            base = ()
        elif first in ('self', 'super'):
            base = logical if first == 'self' else logical[:-1]
            if first == 'super' and not logical:
                return None
        elif logical + (first,) in self.owner:
            base, rest = logical + (first,), rest
        else:
            return None                                     # external crate or local item
        while rest and rest[0] in ('super', 'self'):
            if rest[0] == 'super':
                if not base:
                    return None
                base = base[:-1]
            rest = rest[1:]
        full = base + tuple(s for s in rest if s != 'self')
        limit = len(full) - 1 if call and len(full) > len(base) else len(full)
        for n in range(limit, len(base) - 1, -1):           # longest prefix naming a module
            if full[:n] in self.owner:
                return self.owner[full[:n]]
        return self.owner.get(base)

    def edges(self):
        found = {}
        for logical, src, file, line, segs, call in self.refs:
            dst = self.resolve(logical, segs, call)
            if dst is not None and dst != src and (file, line) not in found.setdefault((src, dst), []):
                found[(src, dst)].append((file, line))
        return found


def sccs(nodes, succ):
    """Tarjan's strongly connected components."""
    index, low, stack, out = {}, {}, [], []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in succ.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            at = stack.index(v)
            out.append(stack[at:])
            del stack[at:]

    for v in nodes:
        if v not in index:
            visit(v)
    return out


def crates(root):
    toml = (root / 'Cargo.toml').read_text() if (root / 'Cargo.toml').is_file() else ''
    m = re.search(r'^\s*members\s*=\s*\[(.*?)\]', toml, re.S | re.M)
    members = re.findall(r'"([^"]+)"', m.group(1)) if m else []
    dirs = [d for pat in members for d in sorted(root.glob(pat))] or \
        sorted({p.parent.parent for p in root.glob('*/src/*.rs') if p.name in ('lib.rs', 'main.rs')})
    for d in dirs:
        roots = [d / 'src' / 'lib.rs', d / 'src' / 'main.rs']
        roots += sorted((d / 'src' / 'bin').glob('*.rs')) + sorted((d / 'src' / 'bin').glob('*/main.rs'))
        roots = [r for r in roots if r.is_file()]
        for r in roots:
            label = d.name if r == roots[0] else f'{d.name} ({r.relative_to(d)})'
            yield Crate(label, r)


def name(mpath):
    return '::'.join(('crate',) + mpath)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('path', nargs='?', help='workspace root (same as --root)')
    ap.add_argument('--root', help='workspace root (default: the repository holding this script)')
    ap.add_argument('--all', action='store_true', help='list every location of each edge')
    args = ap.parse_args()
    root = Path(args.root or args.path or Path(__file__).resolve().parent.parent).resolve()
    n_crates = n_modules = n_edges = 0
    circles = []
    for cr in crates(root):
        edges = cr.edges()
        n_crates, n_modules, n_edges = n_crates + 1, n_modules + len(cr.files), n_edges + len(edges)
        succ = {}
        for src, dst in edges:
            succ.setdefault(src, []).append(dst)
        for comp in sccs(sorted(cr.files), succ):
            if len(comp) > 1:
                circles.append((cr, sorted(comp), edges))
    for cr, comp, edges in circles:
        print(f'{cr.name}: import circle among {len(comp)} modules: '
              + ', '.join(name(m) for m in comp))
        for (src, dst), locs in sorted(edges.items()):
            if src in comp and dst in comp:
                print(f'  {name(src)} -> {name(dst)}' + (f'  ({len(locs)} places)' if len(locs) > 1 else ''))
                for file, (start, line) in locs if args.all else locs[:1]:
                    text = file.read_text(encoding='utf-8', errors='replace').splitlines()
                    at = f'{start}' if start == line else f'{start}-{line}'
                    shown = text[start - 1].strip() + ('' if start == line else f' ... {text[line - 1].strip()}')
                    print(f'    {file.relative_to(root)}:{at}: {shown}')
    verdict = f'{len(circles)} import circle(s)' if circles else 'no import circle'
    print(f'module graph: {n_crates} crates, {n_modules} modules, {n_edges} edges, {verdict}')
    return 1 if circles else 0


if __name__ == '__main__':
    sys.exit(main())
