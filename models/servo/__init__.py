"""The position servo's physics, in one place: the first-order lag the
controller assumes (``lag``) and the effects a real servo adds to it
(``effects``). The plants, the effects stage, the MPC, the state estimator,
the gap replay and the calibration all take their arithmetic from here."""
