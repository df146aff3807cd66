"""Control: the geometric SE(3) tracking law, differential-flatness feed-forward, rotor allocation."""
