import jaxfric as jf


def test_paper_example_builds():
    osc = jf.BeltOscillator.paper_example(D=0.04)
    assert abs(float(osc.V0) - 1 / 1.8) < 1e-12
