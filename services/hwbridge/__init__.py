"""The hardware bridge: the plant as CiA 402 wheel drives on CANopen, and an emulator of such drives."""
