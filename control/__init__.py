"""Control stage: fuzzy controllers (paper, II.F-G), beesight's frontal stage and the velocity
setpoints with sidestep. Pure: numbers in, setpoints out; no OpenCV, no MAVLink."""
