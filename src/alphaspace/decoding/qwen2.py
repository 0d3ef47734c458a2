"""Fast decoding for Qwen2 models on the CPU: greedy by default, sampled per row at a temperature."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

from alphaspace.decoding.grammar import AnswerGrammar, State
from alphaspace.decoding.processor import per_row


class Qwen2Decoder:
    """Greedy decoding for a Hugging Face Qwen2 model with a preallocated key/value cache.

    Same weights and same arithmetic as ``Qwen2ForCausalLM`` (tests check the logits), without the
    per-step overhead of ``generate``; with a grammar, runs of forced tokens go through the model in
    one forward pass, and drafted tokens are checked in the same pass.
    """

    SUPPORTED = ("qwen2",)

    def __init__(self, model: Any, lookahead: int = 8) -> None:
        import torch

        self.lookahead = lookahead  # speculated tokens per step and answer at most (0: none)
        self._reference: list[int] = []  # example answers' tokens, a second source of drafts
        self._reference_index: dict[tuple[int, ...], int] = {}
        self.accepted = 0  # speculated tokens kept, over this decoder's life
        self.forwards = 0  # forward passes, over this decoder's life

        config = model.config
        if config.model_type not in self.SUPPORTED:
            raise ValueError(f"Qwen2Decoder needs a Qwen2 model, got {config.model_type!r}")
        self.heads = config.num_attention_heads
        self.kv_heads = config.num_key_value_heads
        self.head_dim = getattr(config, "head_dim", None) or config.hidden_size // self.heads
        self.eps = config.rms_norm_eps
        inner = model.model
        self.embed = inner.embed_tokens.weight.detach()
        self.layers = []
        for layer in inner.layers:
            attention = layer.self_attn
            projections = (attention.q_proj, attention.k_proj, attention.v_proj)
            weight = torch.cat([p.weight for p in projections]).detach()
            bias = torch.cat([p.bias if p.bias is not None else torch.zeros(p.out_features) for p in projections])
            mlp = layer.mlp
            self.layers.append(
                (
                    layer.input_layernorm.weight.detach(),
                    weight,
                    bias.detach(),
                    attention.o_proj.weight.detach(),
                    layer.post_attention_layernorm.weight.detach(),
                    torch.cat([mlp.gate_proj.weight, mlp.up_proj.weight]).detach(),
                    mlp.down_proj.weight.detach(),
                )
            )
        self.norm = inner.norm.weight.detach()
        self.head = model.lm_head.weight.detach()
        parameters = getattr(config, "rope_parameters", None) or {}
        theta = parameters.get("rope_theta", getattr(config, "rope_theta", 10000.0))
        if parameters.get("rope_type", "default") != "default":
            raise ValueError(f"Qwen2Decoder supports the default rotary embedding, got {parameters.get('rope_type')!r}")
        self.inverse_frequency = 1.0 / (
            theta ** (torch.arange(0, self.head_dim, 2, dtype=torch.float32) / self.head_dim)
        )
        self.max_positions = 0
        self.cos = self.sin = torch.empty(0)

    def _drafts(self) -> Drafts:
        return Drafts(self._reference, self._reference_index)

    @property
    def reference(self) -> list[int]:
        return self._reference

    @reference.setter
    def reference(self, ids: Sequence[int]) -> None:
        self._reference = list(ids)
        self._reference_index = first_ngrams(self._reference)

    def _rotary(self, length: int) -> None:
        import torch

        if length <= self.max_positions:
            return
        positions = torch.arange(length, dtype=torch.float32)
        frequencies = torch.outer(positions, self.inverse_frequency)
        angles = torch.cat([frequencies, frequencies], dim=-1)
        self.cos, self.sin = angles.cos().to(self.embed.dtype), angles.sin().to(self.embed.dtype)
        self.max_positions = length

    def _attend_columns(self, column: int, width: int) -> Any:
        """Attention for one row whose ``width`` new tokens go to cache columns ``column``.. and
        attend causally to the columns before them (``_layers``' ``attend``)."""
        import torch
        import torch.nn.functional as F

        end = column + width
        mask = None if width == 1 else torch.ones(width, end, dtype=torch.bool).tril(column)[None, None]

        def attend(q: Any, k: Any, v: Any, keys: Any, values: Any) -> Any:
            keys[:, :, column:end] = k
            values[:, :, column:end] = v
            return F.scaled_dot_product_attention(
                q, keys[:, :, :end], values[:, :, :end], attn_mask=mask, enable_gqa=self.kv_heads != self.heads
            )

        return attend

    def _forward_rows(self, feeds: list[list[int]], lengths: Sequence[int], caches: list[Any], select: Any) -> Any:
        """Logits at ``select``, indices into the ``feeds``' tokens laid end to end, where each row
        (feed) has cache columns of its own: row b's tokens are written at its columns
        ``lengths[b]``.. and attend to its columns before them and causally to each other. Its
        columns past those a real token filled are never read (a rejected draft is written over
        before the row reaches it). The tokens go through the layers packed, with no padding; only
        attention lays the queries out row by row. ``caches``: one row per feed."""
        import torch
        import torch.nn.functional as F

        batch = len(feeds)
        ids = torch.tensor([token for feed in feeds for token in feed], dtype=torch.long).unsqueeze(0)
        if batch == 1:  # the packed tokens are the row's: a slice of columns, no scatter, no gather
            start = int(lengths[0])
            columns = torch.arange(start, start + len(feeds[0]))
            attend = self._attend_columns(start, len(feeds[0]))
        else:
            sizes = torch.tensor([len(feed) for feed in feeds], dtype=torch.long)
            width = int(sizes.max())
            rows = torch.arange(batch).repeat_interleave(sizes)  # each token's row
            offsets = torch.arange(int(sizes.sum())) - (torch.cumsum(sizes, 0) - sizes)[rows]  # its place in its feed
            starts = torch.tensor(list(lengths), dtype=torch.long)
            columns = starts[rows] + offsets  # its position and cache column
            end = int(columns.max()) + 1
            at = starts[:, None] + torch.arange(width)  # (B, T): each row's query places; past its feed, padding
            mask = (torch.arange(end) <= at[:, :, None]).unsqueeze(1)  # (B, 1, T, end)

            def attend(q: Any, k: Any, v: Any, keys: Any, values: Any) -> Any:
                keys[rows, :, columns] = k[0].transpose(0, 1)
                values[rows, :, columns] = v[0].transpose(0, 1)
                laid = q.new_zeros(batch, self.heads, width, self.head_dim)
                laid[rows, :, offsets] = q[0].transpose(0, 1)
                attended = F.scaled_dot_product_attention(
                    laid, keys[:, :, :end], values[:, :, :end], attn_mask=mask, enable_gqa=self.kv_heads != self.heads
                )
                return attended[rows, :, offsets].transpose(0, 1).unsqueeze(0)

        x = self._layers(ids, columns.clamp(max=self.max_positions - 1).unsqueeze(0), caches, attend)
        last = x[0, select]
        return F.linear(F.rms_norm(last, (last.shape[-1],), self.norm, self.eps), self.head)

    def _layers(self, ids: Any, positions: Any, caches: list[Any], attend: Any) -> Any:
        """The hidden states after every layer; ``attend(q, k, v, keys, values)`` writes a layer's new
        keys and values into its cache and gives the attention's output, (B, heads, T, head_dim)."""
        import torch.nn.functional as F

        batch, width = ids.shape
        self.forwards += 1
        x = F.embedding(ids, self.embed)
        cos = self.cos[positions].unsqueeze(1)
        sin = self.sin[positions].unsqueeze(1)
        q_size, rotated = self.heads * self.head_dim, self.heads + self.kv_heads
        for (norm_in, qkv_weight, qkv_bias, out_weight, norm_post, gate_up, down), (keys, values) in zip(
            self.layers, caches, strict=True
        ):
            hidden = F.rms_norm(x, (x.shape[-1],), norm_in, self.eps)
            # q, k and v side by side are heads + 2 kv_heads heads; one rotary call turns q and k together.
            qkv = F.linear(hidden, qkv_weight, qkv_bias).view(batch, width, rotated + self.kv_heads, self.head_dim)
            qkv = qkv.transpose(1, 2)
            qk = _rope(qkv[:, :rotated], cos, sin)
            q, k = qk[:, : self.heads], qk[:, self.heads :]
            v = qkv[:, rotated:]
            attended = attend(q, k, v, keys, values)
            x = x + F.linear(attended.transpose(1, 2).reshape(batch, width, q_size), out_weight)
            hidden = F.rms_norm(x, (x.shape[-1],), norm_post, self.eps)
            gate, up = F.linear(hidden, gate_up).chunk(2, dim=-1)
            x = x + F.linear(F.silu(gate) * up, down)
        return x

    def generate(
        self,
        prompts: Sequence[Sequence[int]],
        max_new_tokens: int | Sequence[int],
        eos_ids: set[int],
        pad_id: int,
        grammar: AnswerGrammar | Sequence[AnswerGrammar] | None = None,
        sampling: Sequence[Sampler | None] | None = None,
    ) -> list[list[int]]:
        """Continuations of ``prompts`` (token ids), at most ``max_new_tokens`` each (one for all, or
        one per prompt), ending at an end token (not included). ``grammar``: one
        for every prompt, one per prompt, or None (unconstrained). ``sampling``: per prompt, a
        ``Sampler`` (temperature and seed) or None for greedy; without it every row is greedy. The
        prompts decode together, each with cache columns of its own, leaving as they end
        (``RunningBatch``); a lone prompt takes a batch of one."""

        grammars = per_row(grammar, len(prompts))
        limits = [max_new_tokens] * len(prompts) if isinstance(max_new_tokens, int) else list(max_new_tokens)
        samplers = list(sampling) if sampling is not None else [None] * len(prompts)
        if len(limits) != len(prompts) or len(samplers) != len(prompts):
            raise ValueError(f"{len(limits)} limits and {len(samplers)} samplers for {len(prompts)} prompts")
        running = RunningBatch(self, eos_ids, pad_id)
        running.add([list(p) for p in prompts], limits, grammars, samplers, list(range(len(prompts))))
        outputs: list[list[int]] = [[] for _ in prompts]
        while len(running):
            for row, ids in running.step():
                outputs[row] = ids
        return outputs

    @staticmethod
    def _greedy(logits: Any, state: State | None, grammar: AnswerGrammar | None) -> int:
        """The greedy token within the grammar (an end token once the answer is complete)."""
        if grammar is None or state is None:
            return int(logits.argmax())
        allowed = grammar.allowed(state)
        return allowed[0] if len(allowed) == 1 else allowed[int(logits[grammar.allowed_index(state)].argmax())]

    @staticmethod
    def _pick(logits: Any, state: State | None, grammar: AnswerGrammar | None, sampler: Sampler | None) -> int:
        """The next token: greedy, or drawn by ``sampler`` among the tokens the grammar allows."""
        if sampler is None:
            return Qwen2Decoder._greedy(logits, state, grammar)
        if grammar is None or state is None:
            return sampler.draw(logits)
        allowed = grammar.allowed(state)
        return allowed[0] if len(allowed) == 1 else allowed[sampler.draw(logits[grammar.allowed_index(state)])]

    @staticmethod
    def _choose(
        logits: Any, state: State | None, grammar: AnswerGrammar | None, sampler: Sampler | None
    ) -> tuple[list[int], State | None]:
        """The next token (within the grammar) and the run of tokens the grammar forces after it
        (an end token once the answer is complete), with the state they lead to."""
        if grammar is None or state is None:
            return [Qwen2Decoder._pick(logits, None, None, sampler)], state
        run = [Qwen2Decoder._pick(logits, state, grammar, sampler)]
        state = grammar.advance(state, run[0]) if not grammar.is_final(state) else state
        while not grammar.is_final(state):
            forced = grammar.allowed(state)
            if len(forced) != 1:
                break
            run.append(forced[0])
            state = grammar.advance(state, forced[0])
        if grammar.is_final(state):
            run.extend(sorted(grammar.eos_ids)[:1])
        return run, state


class RunningBatch:
    """Iteration-level batching over a ``Qwen2Decoder``: answers join between steps (``add``) and
    each leaves at the step it ends (``step`` hands it back), as vLLM's scheduler does, so a request
    that arrives while others decode waits for one step, not for the batch.

    Each answer has a cache row of its own (the rows are kept together at the front, a leaving
    answer's place taken by the last one) and its own cache columns, from 0: its prompt, then what it
    decoded. A step feeds every answer its chosen token, the run the grammar forces after it and its
    draft (``_Row.propose``); each writes them at its own columns and attends to its own columns only
    (``Qwen2Decoder._forward_rows``), so answers of any lengths and start times share a forward pass
    with no padding columns between them. The rows grow per answer rather than by pages: a row holds
    a whole answer (its prompt plus its token limit), so the cache is rows by that length, grown
    (doubled in rows, half as long again in columns) when an answer needs more and reused as answers
    come and go; paging, which packs answers of unknown length without waste, pays for itself in
    memory where answers are long, while ours are a few hundred tokens.

    The arithmetic is the batch's own (its row count, its columns), so an answer can differ from
    the same prompt decoded alone where two tokens' logits tie to float rounding."""

    def __init__(self, decoder: Qwen2Decoder, eos_ids: set[int], pad_id: int, draft_tokens: int = 128) -> None:
        self.decoder, self.eos_ids, self.pad_id = decoder, set(eos_ids), pad_id
        # Drafted tokens a step feeds at most, shared by the answers (each up to the decoder's
        # lookahead): a lone answer's pass costs its dispatch whatever its width, while at 32
        # answers every token costs arithmetic (in process, 32 answers decode 1.3x faster drafting
        # 4 tokens each than 8).
        self.draft_tokens = draft_tokens
        self.rows: list[_Row] = []  # in cache order
        self.keys: list[Any] = []  # the answers' (key/value) cache rows: (keys, values) per layer
        self.capacity = 0  # columns per row
        self.slots = 0  # rows allocated

    def __len__(self) -> int:
        return len(self.rows)

    @property
    def requests(self) -> list[Any]:
        """What each answer decoding was added with (``add``'s ``request``), in cache order."""
        return [row.request for row in self.rows]

    def add(
        self,
        prompts: Sequence[Sequence[int]],
        limits: Sequence[int],
        grammars: Sequence[AnswerGrammar | None],
        samplers: Sequence[Sampler | None],
        requests: Sequence[Any],
    ) -> None:
        """Prefill new answers (one forward pass for all of them); each decodes from the next step
        and is handed back with its ``request``."""
        import torch

        if not prompts:
            return
        decoder, first = self.decoder, len(self.rows)
        reach = max(len(p) + limit for p, limit in zip(prompts, limits, strict=True))
        self._reserve(first + len(prompts), reach + 2 * (decoder.lookahead + 1) + 16)
        decoder._rotary(reach + decoder.lookahead + 2)
        feeds = [list(prompt) for prompt in prompts]
        select = torch.tensor(list(itertools.accumulate(len(p) for p in feeds)), dtype=torch.long) - 1
        caches = [(k[first : first + len(prompts)], v[first : first + len(prompts)]) for k, v in self.keys]
        with torch.inference_mode():
            last = decoder._forward_rows(feeds, [0] * len(feeds), caches, select)
        for k, (prompt, limit, grammar, sampler, request) in enumerate(
            zip(prompts, limits, grammars, samplers, requests, strict=True)
        ):
            row = _Row(prompt, limit, grammar, sampler, decoder._drafts())
            row.logits, row.request = last[k], request
            self.rows.append(row)

    def step(self) -> list[tuple[Any, list[int]]]:
        """One forward pass for every answer still decoding; the (request, generated ids) of each
        answer that ended (an end token, its limit) in this step, which leaves the batch."""
        import torch

        decoder = self.decoder
        lookahead = min(decoder.lookahead, max(1, self.draft_tokens // max(1, len(self.rows))))
        feeds = [row.propose(self.eos_ids, lookahead) for row in self.rows]
        ended = [row for row, feed in zip(self.rows, feeds, strict=True) if not feed]
        if ended:
            feeds = self._leave([k for k, feed in enumerate(feeds) if not feed], feeds)
        if self.rows:
            width = max(len(feed) for feed in feeds)
            self._reserve(len(self.rows), max(row.length for row in self.rows) + width)
            select, start = [], 0
            for row, feed in zip(self.rows, feeds, strict=True):
                select += [start + column for _, column in row.selected(0, len(feed))]
                start += len(feed)
            lengths = [row.length for row in self.rows]
            caches = [(k[: len(self.rows)], v[: len(self.rows)]) for k, v in self.keys]
            with torch.inference_mode():
                chosen = decoder._forward_rows(feeds, lengths, caches, torch.tensor(select, dtype=torch.long))
            offset = 0
            for row, feed in zip(self.rows, feeds, strict=True):
                decoder.accepted += row.settle(feed, chosen, offset, self.eos_ids)
                offset += len(feed) - row.run + 1
        return [(row.request, row.outputs) for row in ended]

    def drop(self, leaving: Sequence[Any]) -> None:
        """Take the answers added with these ``requests`` out of the batch (a client gone away)."""
        gone = [k for k, row in enumerate(self.rows) if any(row.request is r for r in leaving)]
        self._leave(gone, [[] for _ in self.rows])

    def clear(self) -> None:
        self.rows = []

    def _leave(self, gone: list[int], feeds: list[list[int]]) -> list[list[int]]:
        """Remove the rows ``gone``; the last rows move into their places (their written columns
        copied). The feeds of the rows that stay, in their new order."""
        gone_set = set(gone)
        staying = [k for k in range(len(self.rows)) if k not in gone_set]
        order = list(range(len(staying)))  # new place -> old index
        holes = [k for k in gone if k < len(staying)]
        movers = [k for k in staying if k >= len(staying)]
        for hole, mover in zip(holes, movers, strict=True):
            columns = self.rows[mover].length
            for keys, values in self.keys:
                keys[hole, :, :columns] = keys[mover, :, :columns]
                values[hole, :, :columns] = values[mover, :, :columns]
            order[hole] = mover
        self.rows = [self.rows[k] for k in order]
        return [feeds[k] for k in order]

    def _reserve(self, rows: int, columns: int) -> None:
        """At least ``rows`` cache rows of at least ``columns`` columns, keeping what is written."""
        import torch

        if rows <= self.slots and columns <= self.capacity:
            return
        decoder = self.decoder
        slots = max(rows, min(2 * self.slots, rows + 64)) if rows > self.slots else self.slots
        capacity = max(columns, self.capacity + self.capacity // 2) if columns > self.capacity else self.capacity
        shape = (slots, decoder.kv_heads, capacity, decoder.head_dim)
        keys = []
        for layer in range(len(decoder.layers)):
            # zeros, not empty: attention reads a row's columns past its own, masked, and a masked
            # column's weight is 0 only if its key and value are finite (0 * NaN is NaN).
            pair = (torch.zeros(shape, dtype=decoder.embed.dtype), torch.zeros(shape, dtype=decoder.embed.dtype))
            if self.keys and self.rows:
                used = max(row.length for row in self.rows)
                for new, old in zip(pair, self.keys[layer], strict=True):
                    new[: len(self.rows), :, :used] = old[: len(self.rows), :, :used]
            keys.append(pair)
        self.keys, self.slots, self.capacity = keys, slots, capacity


class _Row:
    """One answer being decoded in a batch: its grammar state, its tokens so far, its drafts, its
    next position (``length``, the tokens its cache holds) and the logits its next token is chosen
    from."""

    def __init__(
        self, prompt: Sequence[int], limit: int, grammar: AnswerGrammar | None, sampler: Sampler | None, drafts: Drafts
    ) -> None:
        self.limit, self.grammar, self.sampler, self.drafts = limit, grammar, sampler, drafts
        drafts.extend(prompt)
        self.state: State | None = grammar.start if grammar is not None else None
        self.outputs: list[int] = []
        self.length = len(prompt)
        self.logits: Any = None
        self.run = 0  # the chosen (not drafted) tokens of the latest feed
        self.request: Any = None  # what a ``RunningBatch`` hands back with the answer
        self.done = False

    def propose(self, eos_ids: set[int], lookahead: int) -> list[int]:
        """The tokens to feed next: the one chosen from ``logits`` and the run the grammar forces
        after it, then (when greedy) a draft of up to ``lookahead``; empty once the answer ends (an
        end token, its limit)."""
        run, self.state = Qwen2Decoder._choose(self.logits, self.state, self.grammar, self.sampler)
        run = run[: self.limit - len(self.outputs)]
        for position, token in enumerate(run):
            if token in eos_ids:
                run = run[:position]
                self.done = True
                break
        self.outputs.extend(run)
        self.drafts.extend(run)
        if len(self.outputs) >= self.limit:
            self.done = True
        self.run = len(run)
        if self.done:
            return []
        draft = self.drafts.lookup(lookahead) if self.sampler is None and lookahead else []
        return run + draft

    def selected(self, row: int, width: int) -> list[tuple[int, int]]:
        """The (row, column) pairs of a feed of ``width`` whose logits ``settle`` reads: the last
        chosen token's and each draft token's."""
        return [(row, self.run - 1 + k) for k in range(width - self.run + 1)]

    def settle(self, feed: list[int], chosen: Any, offset: int, eos_ids: set[int]) -> int:
        """Keep the drafted tokens of ``feed`` while each is the greedy choice (``chosen[offset:]``:
        this row's selected logits); the number kept. The next token's logits follow the last kept."""
        kept = 0
        for token in feed[self.run :]:
            expected = Qwen2Decoder._greedy(chosen[offset + kept], self.state, self.grammar)
            if expected != token or expected in eos_ids or len(self.outputs) >= self.limit:
                break
            if self.grammar is not None:
                self.state = self.grammar.advance(self.state, token)
            self.outputs.append(token)
            self.drafts.extend([token])
            kept += 1
        self.length += self.run + kept
        self.logits = chosen[offset + kept]
        return kept


class Sampler:
    """Sampling at ``temperature`` (> 0) for one row, its own random stream seeded by ``seed``
    (None: a fresh one), so a request's draw does not depend on what shares its batch."""

    def __init__(self, temperature: float, seed: int | None = None) -> None:
        import torch

        if not temperature > 0:
            raise ValueError(f"a sampler needs a temperature above 0, got {temperature}")
        self.temperature = float(temperature)
        self.generator = torch.Generator()
        if seed is None:
            self.generator.seed()
        else:
            self.generator.manual_seed(int(seed))

    def draw(self, logits: Any) -> int:
        import torch

        probabilities = torch.softmax(logits.float() / self.temperature, dim=-1)
        return int(torch.multinomial(probabilities, 1, generator=self.generator))


def draft_lookup(sequence: list[int], length: int, reference: Sequence[int] = ()) -> list[int]:
    """The ``length`` tokens that followed the latest earlier occurrence of ``sequence``'s last 3
    (else 2, else 1) tokens in ``sequence``, or else their first occurrence in ``reference`` (example
    answers: the fixed phrases of the format); empty when there is none."""
    for size in (3, 2, 1):
        if len(sequence) <= size:
            continue
        tail = sequence[-size:]
        for start in range(len(sequence) - size - 1, -1, -1):
            if sequence[start : start + size] == tail:
                return sequence[start + size : start + size + length]
        for start in range(len(reference) - size):
            if list(reference[start : start + size]) == tail:
                return list(reference[start + size : start + size + length])
    return []


DRAFT_SIZES = (3, 2, 1)


def first_ngrams(reference: Sequence[int]) -> dict[tuple[int, ...], int]:
    """Where each n-gram (of ``DRAFT_SIZES``) first starts in ``reference``, among those followed by
    at least one token."""
    index: dict[tuple[int, ...], int] = {}
    for size in DRAFT_SIZES:
        for start in range(len(reference) - size):
            index.setdefault(tuple(reference[start : start + size]), start)
    return index


class Drafts:
    """``draft_lookup`` for a growing sequence, in constant time per token: the latest start of each
    n-gram is kept as tokens arrive, the reference's first starts are indexed once."""

    def __init__(self, reference: Sequence[int], reference_index: dict[tuple[int, ...], int]) -> None:
        self.reference = reference
        self.reference_index = reference_index
        self.sequence: list[int] = []
        self.latest: dict[tuple[int, ...], int] = {}

    def extend(self, tokens: Sequence[int]) -> None:
        for token in tokens:
            self.sequence.append(token)
            length = len(self.sequence)
            for size in DRAFT_SIZES:  # the n-gram that now ends before the last token became a candidate
                start = length - size - 1
                if start >= 0:
                    self.latest[tuple(self.sequence[start : start + size])] = start

    def lookup(self, length: int) -> list[int]:
        sequence = self.sequence
        for size in DRAFT_SIZES:
            if len(sequence) <= size:
                continue
            tail = tuple(sequence[-size:])
            start = self.latest.get(tail)
            if start is not None:
                return sequence[start + size : start + size + length]
            start = self.reference_index.get(tail)
            if start is not None:
                return list(self.reference[start + size : start + size + length])
        return []


def _rope(x: Any, cos: Any, sin: Any) -> Any:
    import torch

    first, second = x.chunk(2, dim=-1)
    return x * cos + torch.cat([-second, first], dim=-1) * sin
