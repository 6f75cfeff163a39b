# The devices, by kind: what every driver shares (device), motion over Modbus, imaging, lights.
add_subdirectory(device)
add_subdirectory(motion)
add_subdirectory(imaging)
add_subdirectory(light)
