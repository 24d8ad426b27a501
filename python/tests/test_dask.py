"""Beyond one machine: the Dask example explains a partitioned Parquet data set (1,000,000
rows in 8 partitions) on a LocalCluster of 2 worker processes, and the result equals one
process explaining every row, value for value."""

import pathlib
import sys

import numpy as np
import pandas as pd

import embexplain
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "examples"))
import dask_explain  # noqa: E402


def test_dask_local_cluster_equals_one_process(tmp_path):
    from dask.distributed import Client, LocalCluster

    dask_explain.make_dataset(str(tmp_path), rows=1_000_000, partitions=8)
    assert len(list(tmp_path.glob("*.parquet"))) == 8
    model = dask_explain.train(str(tmp_path), rounds=20, depth=4)
    explainer = embexplain.TreeExplainer(model)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, Client(cluster) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        phi = dask_explain.explain_with_dask(str(tmp_path), explainer, client)
    x = pd.read_parquet(tmp_path)[[f"f{i}" for i in range(dask_explain.FEATURES)]].to_numpy()
    assert phi.shape == (1_000_000, dask_explain.FEATURES)
    single = explainer.shap_values(x)
    np.testing.assert_array_equal(phi.to_numpy(), single)
    # and the values are XGBoost's own (pred_contribs) on a sample
    import xgboost as xgb

    contribs = model.get_booster().predict(xgb.DMatrix(x[:2000]), pred_contribs=True)[:, :-1]
    scale = np.abs(contribs).max()
    assert np.abs(single[:2000] - contribs).max() <= 1e-4 * scale
