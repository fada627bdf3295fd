# One arc of the planned coast/burn sequence.
uint8 KIND_COAST=0
uint8 KIND_BURN=1

# KIND_COAST or KIND_BURN.
uint8 kind
# Arc start, seconds relative to the answered state's stamp.
float64 start_s
# Arc duration, seconds.
float64 duration_s
