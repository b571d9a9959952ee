"""merge's content check of a shard: its signatures say the chunk files are what the shard wrote, not that what
they say is sound (a shard edited and re-signed passes them). So each shard's own chunks are assembled and sampled
as the build would, in a scratch folder, and ``validate``'s content checks run on that; a failure names the shard,
the chunk file and episode of the first failing row, and that row."""

from __future__ import annotations

import tempfile
from pathlib import Path

from alfredfc.dataset.io import read_jsonl
from alfredfc.errors import BuildError
from alfredfc.inspect.validate import check_contents
from alfredfc.recipe import recipe_dict
from alfredfc.recipe.build import BuildRecipe
from alfredfc.stages import assemble
from alfredfc.stages.chunks import ChunkStore
from alfredfc.stages.shard import shard_chunks


def check_shard(shard_dir: Path, marker: dict, recipe: BuildRecipe, out: Path) -> None:
    """BuildError unless the chunks of the shard in ``shard_dir`` pass ``check_contents`` (the scratch folder lies
    beside ``out``, where the merged dataset's space is)."""
    store = ChunkStore.of(shard_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{out.name}-check-", dir=out.parent) as scratch:
        scratch = Path(scratch)
        pairs, _ = assemble.assemble(scratch, store, shard_chunks(marker), recipe.output, progress=False)
        result = assemble.split_and_sample(scratch, pairs, recipe.split, recipe.samples, recipe.seed)
        manifest = {"recipe": recipe_dict(recipe), "features_dtype": recipe.output.features_dtype}
        problems = check_contents(scratch, {**manifest, "counts": result.counts}, coverage=False)
        if problems:
            located = _located(problems[0], scratch, store, marker)
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            index, count = marker["shard"]
            raise BuildError(
                f"{shard_dir}: shard {index} of {count} fails the content checks of `alfredfc validate` although "
                f"its signatures match (edited and re-signed?): {located}{more}; rebuild that shard"
            )


def _located(problem: str, scratch: Path, store: ChunkStore, marker: dict) -> str:
    """``problem`` (``"<file>:<line>: ..."`` of the scratch dataset) prefixed with the shard's chunk file and the
    episode of that row, where it names a row of a line file."""
    relative, _, rest = problem.partition(":")
    line = rest.partition(":")[0]
    if not line.isdigit() or not (scratch / relative).is_file():
        return problem
    episode = read_jsonl(scratch / relative)[int(line) - 1].get("episode")
    for index, entries in store.entries(shard_chunks(marker)):
        if any(entry.get("episode") == episode for entry in entries):
            return f"{store.entries_file(index)}, episode {episode}: {problem}"
    return problem
