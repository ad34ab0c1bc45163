"""The process the loop controls: the interface (:mod:`.base`), the simulated rig
(:mod:`.sim`) and Modbus TCP (:mod:`.modbus`)."""
