"""The controller node's `approach` choices are exactly the shared variants (tsr_controller.approach.navigation),
and every variant the node can fly is registered for tsr-sil with the same configuration."""
from tsr_controller.approach import navigation
from tsr_controller.controller_params import APPROACH_CHOICES
from tsr_sil import approaches


def test_node_choices_are_the_shared_variants():
    assert set(APPROACH_CHOICES) == {"chapter", *navigation.VARIANTS}


def test_every_node_variant_is_registered_and_flies_in_the_graph():
    for name in navigation.VARIANTS:
        assert name in approaches.APPROACHES
        assert approaches.node_approach(name) == name


def test_the_shipped_tether_aware_plans_from_the_measured_release():
    base, changes = navigation.VARIANTS["tether-aware"]
    assert base == "tether-aware" and changes["plan_start"] == "first-sample"
    assert navigation.VARIANTS["tether-aware-nominal"][1].get("plan_start", "nominal") == "nominal"
