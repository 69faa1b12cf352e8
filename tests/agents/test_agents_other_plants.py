"""Tasks on plants that are not the reference (tests/plants/: a lathe and grinder works with
two racks and two AGVs, no painting, laser or shipping; the same without quality checks),
found by a researcher's trial: what such a plant cannot do was dropped and the order ended
done ("bore a brass disc and paint it red" made a bored disc). Now it is refused."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from flexprod.agents.understand import understand
from flexprod.model import PlantDescription, load_description
from flexprod.model.semantics import initial_state
from flexprod.twin.view import twin_from_description

PLANTS = Path(__file__).resolve().parents[1] / "plants"


def _read(plant: PlantDescription, task: str) -> tuple[str | None, str | None, list[str]]:
    """(refusal kind, reason, features of the first product)."""
    got = understand(task, twin_from_description(plant, "http://127.0.0.1:5010"),
                     initial_state(plant))
    if got.order is None:
        return got.kind, got.reason, []
    return None, None, sorted(got.order.products[0].features)


@pytest.fixture(scope="module")
def metalworks() -> PlantDescription:
    return load_description(PLANTS / "metalworks.yaml")


@pytest.fixture(scope="module")
def no_checks() -> PlantDescription:
    return load_description(PLANTS / "mini_noqc.yaml")


@pytest.mark.parametrize(("task", "word"), [
    ("bore a brass disc and paint it red", "paint"),
    ("bore a brass disc and coat it blue", "coat"),
    ("bore a brass disc and polish it", "polish"),
    ("bore a brass disc with an engraved logo", "engraved"),
    ("drill a brass disc and mill a pocket", "mill"),
    ("face a copper rod and ship it to the customer", "ship"),
    ("bore a brass disc and send it to the customer", "to the customer"),
])
def test_what_the_plant_cannot_do_is_refused(metalworks: PlantDescription, task: str,
                                             word: str) -> None:
    kind, reason, _ = _read(metalworks, task)
    assert kind == "operation", reason
    assert repr(word) in (reason or "")


@pytest.mark.parametrize("task", ["bore a brass disc and test its quality",
                                  "bore a brass disc, inspected"])
def test_a_check_asked_of_a_plant_without_checks_is_refused(no_checks: PlantDescription,
                                                            task: str) -> None:
    kind, reason, _ = _read(no_checks, task)
    assert kind == "operation", reason


def test_what_it_can_do_is_still_read(metalworks: PlantDescription) -> None:
    assert _read(metalworks, "bore a brass disc, do not paint it") == (None, None, ["bored"])
    assert _read(metalworks, "bore a brass disc and inspect it") == (None, None, ["bored"])


def _destination(plant: PlantDescription, task: str) -> str | None:
    got = understand(task, twin_from_description(plant, "http://127.0.0.1:5010"),
                     initial_state(plant))
    assert got.order is not None, got.reason
    return got.order.products[0].destination


@pytest.mark.parametrize(("task", "destination"), [
    # the plant's own word for a slot (its store call's parameter is "bay")
    ("bore a brass disc and store it in bay F2", "rack_done/F2"),
    # a storage module named by its name or id (the piece went to the first rack)
    ("bore a titanium rod and store it in the finished goods rack", "rack_done"),
    ("bore a titanium rod and put it into rack_done", "rack_done"),
    ("take a brass disc from the raw material rack, bore it and store it in the finished "
     "goods rack", "rack_done"),
    ("bore a titanium rod and keep it in the raw material rack", "rack_raw"),
])
def test_a_destination_named_as_the_plant_names_it_is_honoured(
        metalworks: PlantDescription, task: str, destination: str) -> None:
    assert _destination(metalworks, task) == destination


@pytest.fixture(scope="module")
def woodshop() -> PlantDescription:
    return load_description(PLANTS / "woodshop.yaml")


@pytest.mark.parametrize(("task", "colour"), [
    ("coat an oak board with walnut stain", "walnut_stain"),
    ("coat an oak board walnut_stain", "walnut_stain"),
    # a word of a value of two words beside a value of one: no refusal (review)
    ("stain an oak board teal", "teal"), ("coat an oak board with teal stain", "teal")])
def test_a_value_of_two_words_is_read_as_written(woodshop: PlantDescription, task: str,
                                                 colour: str) -> None:
    got = understand(task, twin_from_description(woodshop, "http://127.0.0.1:5010"),
                     initial_state(woodshop))
    assert got.order is not None, got.reason
    assert got.order.products[0].features == {"coated": {"color": colour}}


def test_a_value_the_plant_does_not_offer_is_refused(woodshop: PlantDescription,
                                                     metalworks: PlantDescription) -> None:
    # the default colour was applied ("walnut"); "extra fine" was read as fine
    kind, reason, _ = _read(woodshop, "paint an oak board walnut")
    assert kind == "parameter" and "'walnut_stain'" in (reason or "")
    kind, reason, _ = _read(metalworks, "grind a brass disc with extra fine grit")
    assert kind == "parameter" and "extra fine" in (reason or "")
    assert _read(metalworks, "grind a brass disc with fine grit") == (None, None, ["ground"])


@pytest.mark.parametrize(("task", "features"), [
    # a rate is its own dimension: 0.2 mm/rev is the feed, not the bore (it was refused as
    # a 0.2 mm bore, or as two values for the bore)
    ("bore a brass disc with a feed of 0.2 mm/rev", {"bored": {"feed_mm_rev": 0.2}}),
    ("bore a 10 mm hole in a brass disc at a feed of 0.3 mm per rev",
     {"bored": {"bore_mm": 10, "feed_mm_rev": 0.3}}),
    ("bore a brass disc with a feed of 0.2 mm/r", {"bored": {"feed_mm_rev": 0.2}}),
])
def test_a_rate_sets_the_parameter_in_that_unit(metalworks: PlantDescription, task: str,
                                                features: dict[str, Any]) -> None:
    got = understand(task, twin_from_description(metalworks, "http://127.0.0.1:5010"),
                     initial_state(metalworks))
    assert got.order is not None, got.reason
    assert got.order.products[0].features == features


def test_a_dimension_the_module_lacks_is_named(metalworks: PlantDescription) -> None:
    """"2 mm deep" on a lathe that takes only a bore diameter was "bore 2 mm: takes 3–40";
    "5 mm/s" (a speed the lathe has no parameter for) was a 5 mm bore (review)."""
    kind, reason, _ = _read(metalworks, "bore a brass disc 2 mm deep")
    assert kind == "parameter" and "takes no depth" in (reason or ""), reason
    kind, reason, _ = _read(metalworks, "bore a brass disc at a feed of 5 mm/s")
    assert kind == "parameter" and "length/s" in (reason or ""), reason


def test_a_rework_a_rule_forbids_names_the_rule() -> None:
    """A returned painted nameplate that is to get an engraved logo: the reason was "no
    sequence of skills reaches the features …", not the rule (painting after the laser)."""
    from tests.agents.conftest import add_returned

    plant = load_description()
    state = initial_state(plant)
    add_returned(state, features=["milled", "coated"])
    got = understand("the customer returned a wooden nameplate and wants an engraved logo",
                     twin_from_description(plant, "http://127.0.0.1:5010"), state)
    assert got.order is None and got.kind == "rules"
    assert "rule R6" in (got.reason or "") and "already has coated" in (got.reason or "")


@pytest.mark.parametrize("task", [
    # a plant with checks is asked for one in words its twin lacks: no refusal (review)
    "bore a brass disc with a quality check", "bore a brass disc and test its quality",
    "bore a brass disc, quality control please",
    # a storage named with "deliver": a destination, not shipping
    "bore a brass disc and deliver it to the finished goods rack"])
def test_words_for_what_the_plant_has_are_not_refused(metalworks: PlantDescription,
                                                      task: str) -> None:
    kind, reason, features = _read(metalworks, task)
    assert kind is None, reason
    assert features == ["bored"]


def test_check_its_quality_without_checks_is_refused(no_checks: PlantDescription) -> None:
    kind, reason, _ = _read(no_checks, "bore a brass disc and check its quality")
    assert kind == "operation", reason


@pytest.fixture(scope="module")
def furniture() -> PlantDescription:
    return load_description(PLANTS / "furniture.yaml")


def test_a_storage_named_as_destination_is_no_wish(furniture: PlantDescription) -> None:
    """"the finished goods shelf": its "finished" asked for the spray booth's "finish" (a
    customer's trial: sanded and painted), and "on the …" was dropped."""
    for task in ("sand an oak board and store it in the finished goods shelf",
                 "sand an oak board and put it on the finished goods shelf"):
        got = understand(task, twin_from_description(furniture, "http://127.0.0.1:5010"),
                         initial_state(furniture))
        assert got.order is not None, got.reason
        (product,) = got.order.products
        assert sorted(product.features) == ["sanded"] and product.destination == \
            "finished_shelf", (task, product)


def test_where_a_piece_is_is_not_where_it_goes(metalworks: PlantDescription) -> None:
    # review: "that is in the raw material rack" was read as the destination
    assert _destination(metalworks, "bore the brass disc that is in the raw material rack") \
        is None


@pytest.mark.parametrize(("task", "features"), [
    # a customer's trial: each ended done with the default colour or grit
    ("finish an oak board with clear lacquer", {"sprayed": {"colour": "clear lacquer"}}),
    ("paint an oak board RAL 9010", {"sprayed": {"colour": "RAL 9010"}}),
    ("paint an oak board RAL9010", {"sprayed": {"colour": "RAL 9010"}}),
    ("sand an oak board with P180 grit", {"sanded": {"grit": "P180"}}),
    ("paint an oak board matt black", {"sprayed": {"colour": "matt_black"}}),
])
def test_named_values_with_words_and_numbers_are_read(furniture: PlantDescription, task: str,
                                                      features: dict[str, Any]) -> None:
    got = understand(task, twin_from_description(furniture, "http://127.0.0.1:5010"),
                     initial_state(furniture))
    assert got.order is not None, got.reason
    assert got.order.products[0].features == features


def test_a_value_ruled_out_is_never_the_one_used(furniture: PlantDescription) -> None:
    """"any colour except signal white" was painted signal white (the default)."""
    kind, reason, _ = _read(furniture, "paint an oak board any colour except signal white")
    assert kind == "parameter" and "rules out signal white" in (reason or ""), reason
    got = understand("paint an oak board, not signal white but matt black",
                     twin_from_description(furniture, "http://127.0.0.1:5010"),
                     initial_state(furniture))
    assert got.order is not None and got.order.products[0].features == {
        "sprayed": {"colour": "matt_black"}}


@pytest.mark.parametrize(("task", "features", "destination"), [
    # a customer's word for what one skill does, where the twin says another ("varnish" for
    # the spray booth): an unprocessed board was shipped
    ("varnish an oak board and deliver it to the customer", ["sprayed"], "outside"),
    # a ship word as where it goes ("in the van"): it was stored in the raw rack
    ("sand an oak board and put it in the van", ["sanded"], "outside"),
])
def test_customer_words_for_what_the_plant_does(furniture: PlantDescription, task: str,
                                                features: list[str], destination: str) -> None:
    got = understand(task, twin_from_description(furniture, "http://127.0.0.1:5010"),
                     initial_state(furniture))
    assert got.order is not None, got.reason
    (product,) = got.order.products
    assert sorted(product.features) == features and product.destination == destination


@pytest.fixture(scope="module")
def pcb_line() -> PlantDescription:
    return load_description(PLANTS / "pcb_line.yaml")


def test_details_a_customers_trial_found_dropped(furniture: PlantDescription,
                                                 pcb_line: PlantDescription) -> None:
    """Each was dropped (the default used) or refused although the plant has it."""
    def features(plant: PlantDescription, task: str) -> dict[str, Any]:
        got = understand(task, twin_from_description(plant, "http://127.0.0.1:5010"),
                         initial_state(plant))
        assert got.order is not None, (task, got.reason)
        return got.order.products[0].features

    assert features(furniture, "sand an mdf panel, two passes") == {"sanded": {"passes": 2}}
    assert features(furniture, "paint an oak board matt_black with three coats") == {
        "sprayed": {"colour": "matt_black", "coats": 3}}
    assert features(furniture, "route a chamfer on an oak board 4 mm deep") == {
        "routed": {"profile": "chamfer", "depth_mm": 4}}  # a value, not an unknown operation
    assert features(furniture, "cut a plywood panel to 2 ft") == {
        "cut_to_size": {"length_mm": 609.6}}
    # the plant's own synonym of a material was an unknown workpiece id
    assert sorted(features(pcb_line, "assemble and solder an FR-4 board")) == [
        "populated", "soldered"]


@pytest.mark.parametrize("task", ["populate an fr4 board and x-ray it",
                                  "wash an fr4 board after soldering"])
def test_operations_no_skill_does_are_refused(pcb_line: PlantDescription, task: str) -> None:
    kind, reason, _ = _read(pcb_line, task)
    assert kind == "operation", reason


@pytest.mark.parametrize("task", ["saw an oak board to 1200 x 400 mm",
                                  "saw an oak board to 1200 mm x 400 mm",
                                  "cut an oak board 1200mm x 400mm",
                                  "cut an oak board to 1200 by 400 mm"])
def test_two_sizes_are_length_and_width(furniture: PlantDescription, task: str) -> None:
    """"1200 x 400 mm" was dropped (the saw's defaults, 600 × 300, were cut), and "saw" was
    read as the past of "see", a narrative."""
    got = understand(task, twin_from_description(furniture, "http://127.0.0.1:5010"),
                     initial_state(furniture))
    assert got.order is not None, got.reason
    assert got.order.products[0].features == {
        "cut_to_size": {"length_mm": 1200, "width_mm": 400}}


def test_a_count_times_a_size_stays_a_count() -> None:
    plant = load_description()
    got = understand("drill a 2 x 5 mm hole in a steel sheet",
                     twin_from_description(plant, "http://127.0.0.1:5010"), initial_state(plant))
    assert got.order is not None and got.order.products[0].quantity == 2


def test_a_slot_the_storage_lacks_is_refused(pcb_line: PlantDescription) -> None:
    """"store it in S11" where the store ends at S10: the destination was dropped."""
    kind, reason, _ = _read(pcb_line, "populate an fr4 board and store it in S11")
    assert kind == "stock" and "slot S11" in (reason or ""), reason
    assert _destination(pcb_line, "populate an fr4 board and store it in S05") == \
        "drystore_1/S05"


def test_a_word_before_a_parameters_name_that_is_no_value_is_refused(
        furniture: PlantDescription) -> None:
    """"with fine grit" where the grits are P80…P240: "fine" was dropped and P120 used."""
    kind, reason, _ = _read(furniture, "sand an oak board with fine grit")
    assert kind == "parameter" and "fine grit" in (reason or "") and "P180" in (reason or "")
    assert _read(furniture, "sand an oak board with P180 grit")[0] is None


def test_a_temperature_is_a_unit(pcb_line: PlantDescription) -> None:
    """"solder it at 230 C" was a number without a unit; 300 C is over the oven's 260."""
    got = understand("populate an fr4 board and solder it at 250 °C",
                     twin_from_description(pcb_line, "http://127.0.0.1:5010"),
                     initial_state(pcb_line))
    assert got.order is not None, got.reason
    assert got.order.products[0].features["soldered"] == {"peak_c": 250}
    kind, reason, _ = _read(pcb_line, "populate an fr4 board and solder it at 300 C")
    assert kind == "parameter" and "180–260" in (reason or ""), reason
