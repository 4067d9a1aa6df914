"""Comma-list options whose value starts with a minus sign ('--directions -1,0,-1;...',
'--pose -30,0,0,0,0,0') reach their option instead of being taken for an unknown option."""
from fabsim.app.cli.main import _join_signed_lists, build_parser


def test_signed_lists_are_joined_to_their_option():
    argv = ["hydrograph", "m.obj", "--directions", "-1,0,-1;0,1,-1", "--pose", "-30,0,0,0,0,0", "--out", "d"]
    assert _join_signed_lists(argv) == ["hydrograph", "m.obj", "--directions=-1,0,-1;0,1,-1",
                                        "--pose=-30,0,0,0,0,0", "--out", "d"]
    args = build_parser().parse_args(_join_signed_lists(argv))
    assert args.directions == "-1,0,-1;0,1,-1" and args.pose == "-30,0,0,0,0,0"


def test_options_and_other_values_are_left_alone():
    argv = ["hydrograph", "m.obj", "--directions", "--quiet", "--scale", "-2", "--pose", "-.5,0,0,0,0,0"]
    assert _join_signed_lists(argv) == ["hydrograph", "m.obj", "--directions", "--quiet", "--scale", "-2",
                                        "--pose=-.5,0,0,0,0,0"]


def test_a_negative_number_in_exponent_form_is_a_value():
    # argparse alone takes -1e1 for an unknown option ("expected one argument")
    args = build_parser().parse_args(["device", "thermoform", "--emulate", "--work-z", "-1e1"])
    assert args.work_z_mm == -10.0
    args = build_parser().parse_args(["device", "thermoform", "--emulate", "--work-z", "-2.5E-1"])
    assert args.work_z_mm == -0.25
