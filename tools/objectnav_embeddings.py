#!/usr/bin/env python3
"""The object embeddings of `embex demo objectnav` (thesis chapter 5, Algorithm 2).

Run: python tools/objectnav_embeddings.py [--wordnet /usr/share/wordnet]
Needs: gensim 4.4 and numpy (pip), WordNet 3.0 (Debian: apt-get install wordnet-base).

Reads models/objectnav/household.txt (rooms, furniture, objects placed by a relation to a piece
of furniture) and writes one table per embedding into models/objectnav/, a row per class
(furniture and objects, in the order they first appear in the file):

- embeddings_deepwalk.tsv: DeepWalk on the relation graph (nodes: the four room types, the
  furniture, the objects; an edge joins a piece to its room type and an object to the piece it
  is on, in or near). The thesis's settings: 20 uniform random walks of length 8 from every
  node, skip-gram with hierarchical softmax (as DeepWalk), window 3, 25 dimensions.
- embeddings_text.tsv: a text embedding: gensim's FastText (skip-gram, 50 dimensions, window 5,
  character n-grams 3-6) trained on WordNet 3.0, a sentence per synset made of its lemmas and its
  gloss (definition and examples). Household objects are defined there by what they are for and
  where they are kept; a class name's vector is FastText's vector of that lemma. No pretrained
  vectors are reachable from the registries embex may use, so the corpus is WordNet's.
- embeddings_random.tsv: the control: independent standard normal vectors, 25 dimensions.

Every value is written as the shortest decimal that reads back as the same f32. The runs are
deterministic: one worker thread, fixed seeds, and a hash of the token that does not depend on
PYTHONHASHSEED.
"""

import argparse
import os
import platform
import re
import zlib

import gensim
import numpy as np
from gensim.models import FastText, Word2Vec

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "..", "models", "objectnav")


def stable_hash(s):
    return zlib.crc32(s.encode())


def read_household(path):
    """(room types, classes in first-appearance order, edges as (a, b) name pairs)."""
    rooms, classes, edges, room = [], [], [], None
    for n, line in enumerate(open(path), 1):
        f = line.split()
        if not f or f[0].startswith("#"):
            continue
        if f[0] == "room":
            room = f[1]
            rooms.append(room)
            continue
        if room is None:
            raise SystemExit(f"{path}:{n}: '{f[0]}' before any room")
        name = f[1]
        if name not in classes:
            classes.append(name)
        if f[0] == "furniture":
            edges.append(("room:" + room, name))
        elif f[0] == "object":
            edges.append((name, f[3]))
        else:
            raise SystemExit(f"{path}:{n}: unknown kind '{f[0]}'")
    return rooms, classes, edges


def deepwalk(edges, walks=20, length=8, window=3, dim=25, seed=0):
    nodes = sorted({a for e in edges for a in e})
    adj = {v: set() for v in nodes}
    for a, b in edges:
        adj[a].add(b)
        adj[b].add(a)
    adj = {v: sorted(n) for v, n in adj.items()}
    rng = np.random.default_rng(seed)
    corpus = []
    for _ in range(walks):
        for v in nodes:
            walk = [v]
            while len(walk) < length:
                nbrs = adj[walk[-1]]
                walk.append(nbrs[rng.integers(len(nbrs))])
            corpus.append(walk)
    model = Word2Vec(corpus, vector_size=dim, window=window, min_count=0, sg=1, hs=1, negative=0,
                     workers=1, seed=seed, hashfxn=stable_hash, epochs=5)
    return model.wv, len(nodes), len(corpus)


def wordnet_corpus(wordnet, phrases):
    """A sentence per synset of WordNet's data files: lemmas, then the gloss's words (class
    names of several words joined as their lemma is, so the gloss's 'coffee maker' is the
    lemma coffee_maker)."""
    joined = [(re.compile(r"\b" + p.replace("_", r"[ -]") + r"\b"), p) for p in phrases]
    corpus = []
    for part in ("noun", "verb", "adj", "adv"):
        for line in open(os.path.join(wordnet, f"data.{part}"), encoding="utf-8"):
            if line.startswith("  "):
                continue  # the licence header
            head, _, gloss = line.partition("|")
            f = head.split()
            words = [f[4 + 2 * i].lower() for i in range(int(f[3], 16))]
            words = [re.sub(r"\(.*\)$", "", w) for w in words]  # adjective markers: (a), (p)
            gloss = gloss.lower()
            for pattern, p in joined:
                gloss = pattern.sub(p, gloss)
            corpus.append(words + re.findall(r"[a-z][a-z_']*[a-z]|[a-z]", gloss))
    return corpus


def write_table(path, header, classes, vectors):
    with open(path, "w") as f:
        for h in header:
            f.write(f"# {h}\n")
        for c, v in zip(classes, vectors):
            v = np.asarray(v, dtype=np.float32)
            f.write(c + "\t" + "\t".join(repr(float(x)) for x in v) + "\n")
    print(f"wrote {os.path.relpath(path)} ({len(classes)} classes x {len(vectors[0])})")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--wordnet", default="/usr/share/wordnet", help="folder of WordNet 3.0's data.* files")
    args = ap.parse_args()
    household = os.path.join(OUT, "household.txt")
    rooms, classes, edges = read_household(household)
    versions = (f"python {platform.python_version()}, gensim {gensim.__version__}, "
                f"numpy {np.__version__}")
    made = f"made by tools/objectnav_embeddings.py from models/objectnav/household.txt: {versions}"

    wv, nodes, walks = deepwalk(edges)
    write_table(os.path.join(OUT, "embeddings_deepwalk.tsv"), [
        "DeepWalk on the relation graph of household.txt (room type - furniture - object)",
        made,
        f"{nodes} nodes, {len(edges)} edges; {walks} walks (20 per node) of length 8; skip-gram, "
        "hierarchical softmax, window 3, 25 dimensions, 5 epochs, seed 0",
    ], classes, [wv[c] for c in classes])

    index = os.path.join(args.wordnet, "index.noun")
    if not os.path.exists(index):
        raise SystemExit(f"{index}: not found; install WordNet 3.0 (apt-get install wordnet-base)")
    lemmas = {line.split()[0] for line in open(index, encoding="utf-8") if not line.startswith("  ")}
    corpus = wordnet_corpus(args.wordnet, [c for c in classes if "_" in c])
    tokens = sum(len(s) for s in corpus)
    missing = [c for c in classes if c not in lemmas]
    model = FastText(corpus, vector_size=50, window=5, min_count=1, sg=1, min_n=3, max_n=6,
                     workers=1, seed=0, hashfxn=stable_hash, epochs=10)
    inside = [c for c in classes if c in model.wv.key_to_index]
    write_table(os.path.join(OUT, "embeddings_text.tsv"), [
        "FastText trained on WordNet 3.0 (a sentence per synset: its lemmas and its gloss)",
        made + ", WordNet 3.0 (Debian wordnet-base)",
        f"{len(corpus)} sentences, {tokens} tokens; skip-gram, 50 dimensions, window 5, "
        "character n-grams 3-6, 10 epochs, seed 0",
        f"{len(inside)} of {len(classes)} classes occur in the corpus; the others from their "
        f"character n-grams: {' '.join(c for c in classes if c not in inside) or 'none'}"
        + (f"; not WordNet noun lemmas: {' '.join(missing)}" if missing else ""),
    ], classes, [model.wv[c] for c in classes])

    rng = np.random.default_rng(0)
    write_table(os.path.join(OUT, "embeddings_random.tsv"), [
        "the control: independent standard normal vectors, numpy default_rng(0)",
        made,
        "25 dimensions",
    ], classes, rng.standard_normal((len(classes), 25)))


if __name__ == "__main__":
    main()
