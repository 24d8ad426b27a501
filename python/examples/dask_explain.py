"""Explain a partitioned Parquet data set on a Dask cluster with embex's TreeExplainer.

    python python/examples/dask_explain.py [--rows 1000000] [--partitions 8] [--workers 2]
                                           [--scheduler tcp://HOST:8786] [--dir DIR]

Writes a data set of `--rows` rows in `--partitions` Parquet files (or uses `--dir` if it
already holds one), trains an XGBoost model on a sample, and explains every row with
`map_partitions`: each worker gets the explainer once (pickled as embex's model blob, so the
workers need embex and numpy, not XGBoost), explains its partitions with one thread per
worker, and the attributions come back as a Dask DataFrame with one `phi_<feature>` column
per feature. Without `--scheduler` a LocalCluster of `--workers` processes is started; with
it, the same code runs on a real cluster. Prints the throughput and checks the result against
one process explaining all rows.
"""

import argparse
import os
import tempfile
import time

import numpy as np

import embexplain
FEATURES = 10


def make_dataset(directory, rows, partitions, seed=0):
    """`partitions` Parquet files of float64 features (counts with repeated values, a column
    with NaN, continuous ones) and a target."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    per = -(-rows // partitions)
    for p in range(partitions):
        n = min(per, rows - p * per)
        x = rng.normal(size=(n, FEATURES))
        x[:, 0] = rng.integers(0, 8, n)
        x[:, 1] = np.round(x[:, 1], 1)
        x[rng.random(n) < 0.05, 2] = np.nan
        df = pd.DataFrame(x, columns=[f"f{i}" for i in range(FEATURES)])
        df["y"] = 0.5 * x[:, 0] + np.nan_to_num(x[:, 2]) - x[:, 3] * x[:, 4] + rng.normal(scale=0.1, size=n)
        df.to_parquet(os.path.join(directory, f"part-{p:03d}.parquet"), index=False)
    return directory


def train(directory, rounds=100, depth=6):
    """An XGBoost regressor trained on the first partition."""
    import pandas as pd
    import xgboost as xgb

    first = sorted(f for f in os.listdir(directory) if f.endswith(".parquet"))[0]
    df = pd.read_parquet(os.path.join(directory, first))
    x = df[[f"f{i}" for i in range(FEATURES)]].to_numpy()
    return xgb.XGBRegressor(n_estimators=rounds, max_depth=depth, n_jobs=1, random_state=0).fit(x, df["y"].to_numpy())


def explain_partition(df, explainer):
    """One partition's attributions as a DataFrame (the function `map_partitions` runs)."""
    import pandas as pd

    cols = [f"f{i}" for i in range(FEATURES)]
    phi = explainer.shap_values(df[cols].to_numpy(), n_threads=1)
    return pd.DataFrame(phi, columns=[f"phi_{c}" for c in cols], index=df.index)


def explain_with_dask(directory, explainer, client):
    import dask.dataframe as dd
    import pandas as pd

    ddf = dd.read_parquet(directory)
    meta = pd.DataFrame({f"phi_f{i}": pd.Series(dtype="float32") for i in range(FEATURES)})
    # Scatter the explainer once; every task gets it by reference.
    remote = client.scatter(explainer, broadcast=True)
    return ddf.map_partitions(explain_partition, remote, meta=meta).compute()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--partitions", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", default=None, help="address of a running Dask scheduler")
    ap.add_argument("--dir", default=None, help="a folder of Parquet files (made if empty)")
    args = ap.parse_args(argv)
    from dask.distributed import Client, LocalCluster

    with tempfile.TemporaryDirectory(prefix="embex-dask-") as tmp:
        directory = args.dir or tmp
        if not any(f.endswith(".parquet") for f in os.listdir(directory)):
            make_dataset(directory, args.rows, args.partitions)
        model = train(directory)
        explainer = embexplain.TreeExplainer(model)
        if args.scheduler:
            client = Client(args.scheduler)
            cluster = None
        else:
            cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None)
            client = Client(cluster)
        try:
            t0 = time.perf_counter()
            phi = explain_with_dask(directory, explainer, client)
            t1 = time.perf_counter()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
        import pandas as pd

        x = pd.read_parquet(directory)[[f"f{i}" for i in range(FEATURES)]].to_numpy()
        t2 = time.perf_counter()
        single = explainer.shap_values(x, n_threads=1)
        t3 = time.perf_counter()
        same = np.array_equal(phi.to_numpy(), single)
        print(f"rows={len(phi)} partitions={args.partitions} workers={args.workers}")
        print(f"dask: {len(phi) / (t1 - t0):,.0f} rows/s ({t1 - t0:.2f} s, scheduling and transfer included)")
        print(f"one process, one thread: {len(x) / (t3 - t2):,.0f} rows/s ({t3 - t2:.2f} s)")
        print(f"identical to one process: {same}")
        return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
