"""The generated larger plant: valid, unique ids, spread out, and it works."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from flexprod.errors import DescriptionError
from flexprod.model import parse_description
from flexprod.model.generate import generate_plant
from flexprod.plant.service import create_control_app
from flexprod.plant.simulator import SimulatedPlant


@pytest.fixture(scope="module")
def big():
    return generate_plant()


def test_fifty_module_plant_validates(big) -> None:
    assert len(big.modules) == 50
    ids = [m.id for m in big.modules]
    assert len(set(ids)) == 50
    kinds = [m.kind for m in big.modules]
    assert kinds.count("transport") == 10 and kinds.count("cnc") == 14
    comps = [c.id for m in big.modules for c in m.components]
    assert len(set(comps)) == len(comps)
    positions = {(m.position.x, m.position.y) for m in big.modules}
    assert len(positions) == 50
    robots = [m for m in big.modules if m.kind == "transport"]
    assert len({r.name for r in robots}) == 10 and robots[2].name.endswith("Robotino_3")
    assert all(r.state[0].initial == "storage_1" for r in robots)
    assert len(big.stock) == 12
    assert {w.location.module for w in big.stock} == {"storage_1", "storage_2"}
    # the round trip through the file format validates again
    assert parse_description(big.model_dump()) == big


def test_calls_work_on_the_generated_plant(big) -> None:
    sim = SimulatedPlant(big)
    with TestClient(create_control_app(sim)) as c:
        assert c.post("/storage_2/functionalities/retrieve",
                      json={"slot": "A1"}).status_code == 200
        for name, params in [("move_dock", {"target": "storage_2"}), ("load", {}),
                             ("undock", {}), ("move_dock", {"target": "cnc_14"}),
                             ("unload", {})]:
            r = c.post(f"/robotino_10/functionalities/{name}", json=params)
            assert r.status_code == 200, r.text
        assert c.get("/cnc_14/status").json()["places"]["port"] == "wp-aluminium-1"
        # the other robots are untouched: each has its own state
        assert c.get("/robotino_1/status").json()["vars"]["docked"] is False
        assert c.post("/cnc_14/functionalities/clamp").status_code == 200
        assert c.post("/cnc_13/functionalities/clamp").status_code == 409


def test_small_and_impossible_requests() -> None:
    small = generate_plant(n_cnc=1, n_robots=2, n_painting=0, n_laser=0, n_inspection=0,
                           n_storage=1, stock_per_material=1)
    assert [m.id for m in small.modules] == ["storage_1", "robotino_1", "robotino_2", "cnc_1"]
    with pytest.raises(ValueError, match="do not fit"):
        generate_plant(n_storage=1, stock_per_material=5)
    with pytest.raises(ValueError, match="at least one module"):
        generate_plant(n_cnc=0, n_robots=0, n_painting=0, n_laser=0, n_inspection=0,
                       n_storage=0)


def test_generated_description_errors_are_caught(big) -> None:
    raw = big.model_dump()
    raw["modules"][5]["id"] = raw["modules"][4]["id"]
    with pytest.raises(DescriptionError, match="duplicate module id"):
        parse_description(raw)


def test_public_surface_is_explicit() -> None:
    import flexprod.plant as plant

    assert sorted(plant.__all__) == sorted(set(plant.__all__))
    for name in plant.__all__:
        assert getattr(plant, name) is not None
