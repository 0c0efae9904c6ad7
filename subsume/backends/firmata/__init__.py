"""Any Arduino-class board running the stock StandardFirmata sketch, through pyfirmata2."""
