//! placeholder until the simulator lands (the sim helper replaces this file).
