import pytest

from tests.envs.quadrotor.run_fixture import make_run_folder


@pytest.fixture(scope="session")
def mrbt_run_folder(tmp_path_factory):
    """A DroneSupplier MRBT run folder (one seed) with randomly initialised parameters."""
    return make_run_folder(tmp_path_factory.mktemp("runs") / "dronesupplier-mrbt", ablation="mrbt", seeds=1)
