"""``AnswerGrammar``: the answer grammar over one tokenizer's vocabulary, its masks and states, and
its copies grounded in one scene (``AnswerGrammar.grounded``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from alphaspace.decoding.expressions import line_value, pending_value
from alphaspace.decoding.grounding import (
    HEADER_START,
    REFUSED,
    Header,
    HeaderContext,
    grounded_pieces,
    header_options,
    shortest_lines,
)
from alphaspace.decoding.pieces import (
    THINK_CLOSE,
    THINK_OPEN,
    Choice,
    Cited,
    End,
    Fork,
    Literal,
    Number,
    Quote,
    Reasoning,
    answer_pieces,
    cell_run,
    symbols,
)
from alphaspace.tasks.schema import PICK_AND_PLACE, PlanSchema
from alphaspace.world import MAX_Z


def _trie_node(trie: dict[str, Any], prefix: Sequence[str]) -> dict[str, Any] | None:
    """The subtree of ``trie`` after ``prefix``; None when the trie holds no such prefix."""
    node = trie
    for symbol in prefix:
        node = node.get(symbol)
        if not isinstance(node, dict):
            return None
    return node


@dataclass(frozen=True)
class _Complete:
    """A trie leaf: the header's context after the line that ends here."""

    after: Any


# A state is (piece index, progress, memory). Progress: the symbols matched of a Literal, the digits so
# far of a Number, the symbols so far of a Quote or Cited run, (context, the current line's symbols)
# in a Header, the tokens spent in the Reasoning (with the current line, when it calculates), 0
# otherwise. Memory: (the cells the header cited, the values the reasoning computed); it stays empty
# in a grammar that is not grounded.
Memory = tuple[tuple[tuple[str, ...], ...], tuple[int, ...]]
DEFAULT_REASONING_BUDGET = 384  # tokens of reasoning an answer may write (``AnswerGrammar``)
State = tuple[int, Any, Memory]
TrieNode = tuple[dict[str, Any], list[int]]
NO_MEMORY: Memory = ((), ())


class AnswerGrammar:
    """The answer grammar over one tokenizer's vocabulary.

    ``prefill`` is text the prompt already ends with (a chat template that opens ``<think>`` itself);
    ``reasoning_budget`` caps the reasoning's tokens, after which only ``</think>`` is allowed, so the
    steps always fit in the generation budget.
    """

    def __init__(
        self,
        tokenizer: Any,
        prefill: str = "",
        reasoning_budget: int = DEFAULT_REASONING_BUDGET,
        steps: int | None = None,
        free_unsupported: bool = False,
        schema: PlanSchema = PICK_AND_PLACE,
    ) -> None:
        self.free_unsupported = free_unsupported  # grounded copies: ``grounding.refusal_options``
        self.schema = schema  # how a grounded copy lays out the steps
        self.steps = schema.count if steps is None else steps
        self.pieces = answer_pieces(self.steps)
        self.prefill = prefill
        self.reasoning_budget = reasoning_budget
        self.eos_ids = eos_ids(tokenizer)
        special = set(tokenizer.all_special_ids) | unspelt_ids(tokenizer)
        size = len(tokenizer)
        self.token_symbols: list[tuple[str, ...] | None] = []
        for token_id in range(size):
            if token_id in special:
                self.token_symbols.append(None)
                continue
            text = tokenizer.decode([token_id], skip_special_tokens=False, clean_up_tokenization_spaces=False)
            self.token_symbols.append(symbols(text) if text else None)
        self.vocab_size = size
        reasoning_ids = []
        self.close_ids = []
        for token_id, syms in enumerate(self.token_symbols):
            if not syms:
                continue
            # The reasoning is free text with semantic tokens; a '<' outside one could spell a tag.
            if syms == (THINK_CLOSE,):
                self.close_ids.append(token_id)
            elif not any(s in (THINK_OPEN, THINK_CLOSE, "<") for s in syms):
                reasoning_ids.append(token_id)
        self.reasoning_ids = sorted(reasoning_ids + self.close_ids)
        # The vocabulary as a trie of symbols (node: (children by symbol, the tokens that end there)), so
        # that ``allowed`` steps the grammar once per prefix its candidate tokens share.
        self.token_trie: TrieNode = ({}, [])
        for token_id, syms in enumerate(self.token_symbols):
            node = self.token_trie
            for symbol in syms or ():
                node = node[0].setdefault(symbol, ({}, []))
            if syms:
                node[1].append(token_id)
        # Whether every token that holds a digit holds none of the steps' punctuation (see _key).
        punctuation = {s for piece in self.pieces[3:] if isinstance(piece, Literal) for s in piece.symbols}
        punctuation -= {str(d) for d in range(10)}
        self.digits_alone = not any(
            any(s.isdigit() for s in syms) and any(s in punctuation for s in syms)
            for syms in self.token_symbols
            if syms
        )
        # Masks, next states and mask tensors: this grammar's, and (``shared``) those of the pieces from
        # ``shared_from`` on, which every grounded copy has alike.
        self._local: tuple[dict, dict, dict] = ({}, {}, {})
        self._shared = self._local
        self.shared_from = len(self.pieces)
        self._grounded_shared: tuple[dict, dict, dict] = ({}, {}, {})
        self._values: dict[str, list[int]] = {}  # a calculating reasoning's masks, by the value's rest
        self._resolved: dict[tuple[Any, Memory], Any] = {}
        self._symbol_steps: dict[tuple[State, str], State | None] = {}
        self._header_tries: dict[tuple[HeaderContext, bool], dict[str, Any]] = {}
        self._header_steps: dict[tuple[Any, ...], dict[str, Any]] = {}  # _header_next's answers
        self.start = self._start()

    def _start(self) -> State:
        start: State | None = (0, 0, NO_MEMORY)
        for symbol in symbols(self.prefill):
            start = self._advance_symbol(start, symbol) if start is not None else None
        if start is None:
            raise ValueError(f"the generation prompt's prefill {self.prefill!r} does not start an answer")
        return start

    def grounded(self, lines: Sequence[str], point: str | None = None, instruction: str = "") -> AnswerGrammar:
        """This grammar narrowed to one scene; ``lines`` are its objects' compact lines
        (``tokens.compact_line``), ``point`` the line of the point a task names (``tokens.point_line``),
        ``instruction`` the task's text (its "the ..." phrases are the names the reasoning may copy).

        * ``Tallest:``, ``Source:`` and ``Target:`` each quote one of the lines whole (the target may
          also be the point), each role first copying a noun phrase of the instruction that fits the
          line it quotes; a relative phrase's resolution lists its candidates with their own values
          and the role's line is the candidate with the best value; the height lines follow
          (``Header``);
        * in any further line's sum (``... = 7 + 25 + 3 = ``) the value is the sum of what the model
          wrote before it;
        * each step's cell is the source's (grasp) or the target's (release), its Z the height line
          and its orientation and gripper the values the grammar's plan schema gives it
          (``tasks.schema``; the pick and place's by default: safe, grasp, grasp, safe, safe,
          release, release);
        * instead of the source's line, or of the target's after it, a refusal line the scene bears
          out ends the answer (``grounding.refusal_options``; ``free_unsupported``: also
          ``Request: unsupported`` where a target could be quoted).

        The model still chooses which phrase names each role, and whether to plan or refuse where
        both are open.
        The copy shares the tokenizer tables, and the masks past the quotes, with every other copy.
        """
        copy = object.__new__(AnswerGrammar)
        copy.__dict__.update(self.__dict__)
        if not self.schema.grounds:
            raise ValueError(
                f"the {self.schema.name} plan schema cannot be grounded: the grounded header writes the pick and "
                "place's reasoning (roles source and target, heights grasp, safe, release); decode it ungrounded"
            )
        copy.pieces = grounded_pieces(lines, point, self.steps, instruction, self.free_unsupported, self.schema)
        copy._local = ({}, {}, {})
        copy._symbol_steps, copy._resolved = {}, {}  # keyed by states with this answer's memory
        copy._header_tries, copy._header_steps = {}, {}
        copy._shared = self._grounded_shared
        copy.shared_from = next(i for i, piece in enumerate(copy.pieces) if isinstance(piece, Reasoning))
        copy.start = copy._start()
        return copy

    def _key(self, state: State) -> tuple[tuple[dict, dict, dict], Any, str]:
        """The caches for ``state``, its key in them, and what the key is:

        * ``stripped``: past the quotes, where no piece near ``state`` reads the memory, (piece,
          progress), in the caches every grounded copy shares;
        * ``content``: a cited run, by what it may be and the two pieces after it (the seven steps
          cite the same runs), in this copy's caches, for the mask only. Where no token holds a digit
          and the steps' punctuation together (``digits_alone``: ours; Qwen2's tokenizer splits
          digits too), no token reaches past those pieces, whose ends are followed by a number;
        * ``state``: the whole state, in this copy's caches.
        """
        index = state[0]
        piece = self.pieces[index]
        if isinstance(piece, Cited) and self.digits_alone:
            resolved = self._resolve(piece, state[2])
            return self._local, (resolved, state[1], *self.pieces[index + 1 : index + 3]), "content"
        if index < self.shared_from or any(isinstance(p, Cited) for p in self.pieces[index : index + 2]):
            return self._local, state, "state"
        return self._shared, (index, state[1]), "stripped"

    # -- symbol level
    def _following(self, index: int, memory: Memory) -> State:
        """The start of the piece after ``index``."""
        return self._start_of(index + 1, memory)

    def _start_of(self, index: int, memory: Memory) -> State:
        piece = self.pieces[index]
        if isinstance(piece, Header):
            return (index, (HEADER_START, (), 0), memory)
        return (index, (0, "") if isinstance(piece, Reasoning) and piece.calculates else 0, memory)

    def can_end(self, state: State) -> bool:
        """Whether the answer may end in ``state``: at the ``End``, a ``Fork`` one of whose
        alternatives is the end, or a number with digits before one."""
        index, progress, memory = state
        piece = self.pieces[index]
        if isinstance(piece, End):
            return True
        if isinstance(piece, Fork):
            return any(self.can_end(self._start_of(alt, memory)) for alt in piece.alternatives)
        if isinstance(piece, Number) and progress:
            return self.can_end(self._following(index, memory))
        if isinstance(piece, Quote) and progress and tuple(progress) in piece.options:
            return self.can_end(self._following(index, memory))
        return False

    def _resolve(self, piece: Any, memory: Memory) -> Any:
        """A Cited piece as the Quote (or fallback) it stands for under ``memory``; other pieces as they are."""
        if not isinstance(piece, Cited):
            return piece
        key = (piece, memory)
        resolved = self._resolved.get(key)
        if resolved is None:
            resolved = self._resolved[key] = resolve_cited(piece, memory, self.schema)
        return resolved

    @staticmethod
    def _quote_options(piece: Quote, prefix: tuple[str, ...]) -> list[int]:
        """Indices of ``piece``'s options that start with ``prefix``."""
        return [k for k, option in enumerate(piece.options) if option[: len(prefix)] == prefix]

    def _header_next(
        self, piece: Header, context: HeaderContext, prefix: tuple[str, ...], spent: int
    ) -> dict[str, Any]:
        """For each symbol that may follow ``prefix`` in the header's current line: the context after
        the line when the symbol completes it, else None. Once ``spent`` reaches the reasoning budget,
        only the lines that end the header soonest (``shortest_lines``)."""
        over = spent >= self.reasoning_budget
        key = (id(piece), context, prefix, over)
        following = self._header_steps.get(key)
        if following is not None:
            return following
        found = _trie_node(self._header_trie(piece, context, over), prefix)
        if found is None:  # the budget ran out during this line: it goes on as it began
            found = _trie_node(self._header_trie(piece, context, False), prefix)
        assert found is not None
        following = {symbol: child.after if isinstance(child, _Complete) else None for symbol, child in found.items()}
        self._header_steps[key] = following
        return following

    def _header_trie(self, piece: Header, context: HeaderContext, over: bool) -> dict[str, Any]:
        """The context's lines as a trie (symbol -> subtree, or the context after a complete line);
        ``over``: only the lines that end the header soonest."""
        trie = self._header_tries.get((context, over))
        if trie is None:
            trie = {}
            options = header_options(piece, context)
            for option, after in shortest_lines(options, context) if over else options:
                node = trie
                for symbol in option[:-1]:
                    node = node.setdefault(symbol, {})
                node[option[-1]] = _Complete(after)
            self._header_tries[(context, over)] = trie
        return trie

    def _header_end(self, index: int, piece: Header, ending: Any, memory: Memory) -> State:
        """The state after the header's value lines: the cells of the places the steps go to cited
        (``PlanSchema.places``: the roles' lines, the target's point, the points), the values
        computed."""
        cells, values = header_memory(piece, ending)
        return self._following(index, ((*memory[0], *cells), (*memory[1], *values)))

    def _advance_symbol(self, state: State, symbol: str) -> State | None:
        index, _, memory = state
        piece = self.pieces[index]
        if isinstance(piece, (Quote, Cited, Header)):  # many candidate tokens start alike: keep each symbol's step
            key = (state, symbol)
            if key in self._symbol_steps:
                return self._symbol_steps[key]
            result = self._piece_symbol(state, self._resolve(piece, memory), symbol)
            self._symbol_steps[key] = result
            return result
        return self._piece_symbol(state, piece, symbol)

    def _piece_symbol(self, state: State, piece: Any, symbol: str) -> State | None:
        index, progress, memory = state
        if isinstance(piece, Literal):
            if piece.symbols[progress] != symbol:
                return None
            if progress + 1 < len(piece.symbols):
                return (index, progress + 1, memory)
            return self._following(index, memory)
        if isinstance(piece, Choice):
            return self._following(index, memory) if symbol in piece.options else None
        if isinstance(piece, Fork):
            for alternative in piece.alternatives:
                result = self._advance_symbol(self._start_of(alternative, memory), symbol)
                if result is not None:
                    return result
            return None
        if isinstance(piece, Number):
            digits = progress or ""
            if symbol.isdigit() and len(symbol) == 1:
                grown = digits + symbol
                if digits == "0" or int(grown) > piece.high:
                    return None
                return (index, grown, memory)
            if not digits:
                return None
            return self._advance_symbol(self._following(index, memory), symbol)
        if isinstance(piece, Quote):
            prefix = progress or ()
            options = self._quote_options(piece, prefix)
            if any(len(piece.options[k]) > len(prefix) and piece.options[k][len(prefix)] == symbol for k in options):
                return (index, (*prefix, symbol), memory)
            if not any(len(piece.options[k]) == len(prefix) for k in options):
                return None
            return self._advance_symbol(self._following(index, memory), symbol)
        if isinstance(piece, Header):
            context, prefix, spent = progress
            following = self._header_next(piece, context, prefix, spent)
            if symbol not in following:
                return None
            after = following[symbol]
            if after is None:
                return (index, (context, (*prefix, symbol), spent), memory)
            if after[0] == "end":
                return self._header_end(index, piece, after, memory)
            if after == REFUSED:  # the line wrote the refusal: the answer ends
                return (len(self.pieces) - 1, 0, memory)
            return (index, (after, (), spent), memory)
        if isinstance(piece, Reasoning):
            if symbol in (THINK_OPEN, "<"):  # as in reasoning_ids
                return None
            if not piece.calculates:
                return self._following(index, memory) if symbol == THINK_CLOSE else state
            spent, line = progress
            rest = pending_value(line)
            # </think> may cut a value short (allowed() offers it then only once the budget is spent).
            if symbol != THINK_CLOSE and rest is not None and (symbol != rest[0] if rest else symbol.isdigit()):
                return None
            if symbol in ("\n", THINK_CLOSE):
                value = line_value(line)
                if value is not None:
                    memory = (memory[0], (*memory[1], value))
                if symbol == THINK_CLOSE:
                    return self._following(index, memory)
                return (index, (spent, ""), memory)
            return (index, (spent, line + symbol), memory)
        return None  # End takes no symbol

    def _first_symbols(self, state: State) -> list[str]:
        """The symbols a token may start with in ``state``."""
        index, progress, memory = state
        piece = self._resolve(self.pieces[index], memory)
        if isinstance(piece, Literal):
            return [piece.symbols[progress]]
        if isinstance(piece, Choice):
            return sorted(piece.options)
        if isinstance(piece, Fork):
            return sorted({s for alt in piece.alternatives for s in self._first_symbols(self._start_of(alt, memory))})
        if isinstance(piece, Number):
            digits = [str(d) for d in range(10)]
            return digits + self._first_symbols(self._following(index, memory)) if progress else digits
        if isinstance(piece, Quote):
            prefix = progress or ()
            firsts: set[str] = set()
            for k in self._quote_options(piece, prefix):
                option = piece.options[k]
                if len(option) > len(prefix):
                    firsts.add(option[len(prefix)])
                else:
                    firsts.update(self._first_symbols(self._following(index, memory)))
            return sorted(firsts)
        if isinstance(piece, Header):
            return sorted(self._header_next(piece, *progress))
        return []

    # -- token level
    def advance(self, state: State, token_id: int) -> State:
        """The state after ``token_id`` (which must be allowed in ``state``)."""
        piece = self.pieces[state[0]]
        if isinstance(piece, Header):
            # The header's tokens count toward the reasoning budget, so the steps always fit.
            result = self._advance_token(state, token_id)
            if result is None:
                raise ValueError(f"token {token_id} is not allowed in grammar state {state}")
            spent = state[1][2] + 1
            if result[0] == state[0]:
                return (result[0], (*result[1][:2], spent), result[2])
            if isinstance(self.pieces[result[0]], Reasoning):
                return (result[0], (result[1][0] + spent, result[1][1]), result[2])
            return result
        if isinstance(piece, Reasoning):
            if not piece.calculates:
                return (
                    self._following(state[0], state[2])
                    if token_id in self.close_ids
                    else (state[0], state[1] + 1, state[2])
                )
            result = self._advance_token(state, token_id)
            if result is None:
                raise ValueError(f"token {token_id} is not allowed in grammar state {state}")
            if result[0] == state[0]:
                result = (result[0], (result[1][0] + 1, result[1][1]), result[2])
            return result
        caches, key, kind = self._key(state)
        following = caches[1]
        if kind == "content":
            key = state
        cached = following.get((key, token_id))
        if cached is not None:
            return (*cached, state[2]) if kind == "stripped" else cached
        if token_id in self.eos_ids and self.can_end(state):
            return (len(self.pieces) - 1, 0, state[2]) if not self.is_final(state) else state
        result = self._advance_token(state, token_id)
        if result is None:
            raise ValueError(f"token {token_id} is not allowed in grammar state {state}")
        following[(key, token_id)] = result[:2] if kind == "stripped" else result
        return result

    def _advance_token(self, state: State, token_id: int) -> State | None:
        syms = self.token_symbols[token_id] if token_id < self.vocab_size else None
        if not syms:
            return None
        current: State | None = state
        for symbol in syms:
            if current is None or isinstance(self.pieces[current[0]], End):
                return None
            current = self._advance_symbol(current, symbol)
        return current

    def allowed_index(self, state: State) -> Any:
        """``allowed(state)`` as a cached tensor of token ids (for indexing logits)."""
        import torch

        allowed = self.allowed(state)
        cache = self._key(state)[0][2]
        key = id(allowed)
        index = cache.get(key)
        if index is None or len(index) != len(allowed):
            index = cache[key] = torch.tensor(allowed, dtype=torch.long)
        return index

    def is_final(self, state: State) -> bool:
        return isinstance(self.pieces[state[0]], End)

    def allowed(self, state: State) -> list[int]:
        """Token ids allowed in ``state``, in increasing order."""
        piece = self.pieces[state[0]]
        if isinstance(piece, Reasoning):
            if not piece.calculates:
                return self.close_ids if state[1] >= self.reasoning_budget else self.reasoning_ids
            spent, line = state[1]
            if spent >= self.reasoning_budget:
                return self.close_ids
            rest = pending_value(line)
            return self.reasoning_ids if rest is None else self._value_ids(rest)
        caches, key, kind = self._key(state)
        allowed_cache, next_cache, _ = caches
        cached = allowed_cache.get(key)
        if cached is not None:
            return cached
        next_key = state if kind == "content" else key
        if isinstance(piece, End):
            allowed = sorted(self.eos_ids)
        else:
            reached: dict[int, State] = {}
            roots = self.token_trie[0]
            for symbol in set(self._first_symbols(state)):
                if symbol in roots:
                    self._walk(state, symbol, roots[symbol], reached)
            allowed = sorted(reached)
            for token_id in allowed:
                result = reached[token_id]
                next_cache[(next_key, token_id)] = result[:2] if kind == "stripped" else result
            if self.can_end(state):
                allowed = sorted({*allowed, *self.eos_ids})
        allowed_cache[key] = allowed
        return allowed

    def _walk(self, state: State, symbol: str, node: TrieNode, reached: dict[int, State]) -> None:
        """Step ``state`` by ``symbol`` and on down the token trie from ``node`` (the symbol's): every
        token that ends on the way gets the state it leads to in ``reached``, as ``_advance_token``
        would give it."""
        if isinstance(self.pieces[state[0]], End):
            return
        after = self._advance_symbol(state, symbol)
        if after is None:
            return
        for token_id in node[1]:
            reached[token_id] = after
        children = node[0]
        if not children:
            return
        following = self._next_symbols(after)
        if following is None:
            for next_symbol, child in children.items():
                self._walk(after, next_symbol, child, reached)
            return
        for next_symbol in following:
            child = children.get(next_symbol)
            if child is not None:
                self._walk(after, next_symbol, child, reached)

    def _next_symbols(self, state: State) -> Any:
        """The only symbols ``_advance_symbol`` may take in ``state``, where the piece says them
        outright (a literal, a choice, the header's line, a quote with no option complete yet); None
        where any symbol must be tried."""
        index, progress, memory = state
        piece = self._resolve(self.pieces[index], memory)
        if isinstance(piece, Literal):
            return (piece.symbols[progress],)
        if isinstance(piece, Choice):
            return piece.options
        if isinstance(piece, Header):
            return self._header_next(piece, *progress)
        if isinstance(piece, Quote):
            prefix = progress or ()
            size = len(prefix)
            options = [piece.options[k] for k in self._quote_options(piece, prefix)]
            if any(len(option) == size for option in options):
                return None  # the quote may end here and the next piece take the symbol
            return {option[size] for option in options}
        if isinstance(piece, End):
            return ()
        return None

    def _value_ids(self, rest: str) -> list[int]:
        """Reasoning tokens that go on with a value's remaining characters ``rest`` (``""``: any
        token that does not start with a digit)."""
        cached = self._values.get(rest)
        if cached is not None:
            return cached
        allowed = []
        for token_id in self.reasoning_ids:
            text = "".join(self.token_symbols[token_id] or ())
            if not rest:
                ok = not text[:1].isdigit()
            else:
                ok = rest.startswith(text) or (text.startswith(rest) and not text[len(rest) : len(rest) + 1].isdigit())
            if ok:
                allowed.append(token_id)
        self._values[rest] = allowed
        return allowed


def header_memory(header: Header, ending: Any) -> Memory:
    """What a header that ends with ``ending`` (``("end", source, target, values, extra)``) leaves
    the steps: the cells of the places they go to (``PlanSchema.places``: the roles' lines, the
    target's point, the points), and the values computed."""
    _, source, target, values, extra = ending
    target_line = header.lines[target] if target >= 0 else header.point
    assert target_line is not None
    quoted = [header.lines[source], target_line, *(header.lines[k] for k in extra), *header.named_points]
    return tuple(cell_run(line) for line in quoted), tuple(values)


def resolve_cited(piece: Cited, memory: Memory, schema: PlanSchema) -> Any:
    """``piece`` as the Quote of the runs it may be under ``memory`` (the header's cells and the
    values computed, ``_header_end``), laid out by ``schema``: a step's cell the place it goes to,
    its Z or yaw the value line it names; its fallback where no run fits."""
    if piece.kind == "cells":
        cells = memory[0]
        places = ("source", "target", *(r for r in schema.places if r not in ("source", "target")))
        if piece.at in places and len(cells) == len(places):  # the header's, in that order
            cells = (cells[places.index(piece.at)],)
        options = tuple(dict.fromkeys(cells))
    else:
        values = memory[1]
        heights = schema.heights
        if piece.at is not None and len(values) >= len(heights):  # the height lines come first
            values = (values[heights.index(piece.at)],)
        high = piece.fallback.high if isinstance(piece.fallback, Number) else MAX_Z  # a Z, or a yaw
        options = tuple(tuple(str(v)) for v in dict.fromkeys(values) if 0 <= v <= high)
    return Quote(options) if options or piece.fallback is None else piece.fallback


def unspelt_ids(tokenizer: Any) -> set[int]:
    """The tokens of a byte-level BPE vocabulary (its decoder ``ByteLevel``) whose strings hold a
    character outside the byte alphabet (a bare space beside "Ġ", " prism" learnt across an added
    token): they decode to text that no encoding yields, and llguidance reads them as no text at
    all, so neither grammar may take them (none for any other vocabulary; added tokens are spelt as
    they are)."""
    backend = getattr(tokenizer, "backend_tokenizer", None)
    if backend is None or type(backend.decoder).__name__ != "ByteLevel":
        return set()
    from tokenizers import pre_tokenizers

    alphabet = set(pre_tokenizers.ByteLevel.alphabet())
    added = set(tokenizer.added_tokens_decoder)
    strings = tokenizer.convert_ids_to_tokens(list(range(len(tokenizer))))
    return {k for k, string in enumerate(strings) if k not in added and string and not set(string) <= alphabet}


def eos_ids(tokenizer: Any) -> set[int]:
    ids = set()
    if tokenizer.eos_token_id is not None:
        ids.add(int(tokenizer.eos_token_id))
    return ids
