camera_name: 'D435i'
xres: 320
yres: 240
fx: 307.183500
fy: 307.352500
cx: 162.288500
cy: 120.036000
