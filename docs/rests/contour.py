import sys, math, re
def poly(nc):
    pts=[(0.0,0.0)]; x=y=0.0
    for l in open(nc):
        l=l.split('(')[0].upper()
        mx=re.search(r'X(-?[\d.]+)',l); my=re.search(r'Y(-?[\d.]+)',l)
        if (mx or my) and re.match(r'\s*(G0|G1|X|Y)',l):
            if mx: x=float(mx.group(1))
            if my: y=float(my.group(1))
            pts.append((x,y))
    return pts
def rd(f):
    return {round(float(l.split(',')[0])*1000): tuple(map(float,l.split(',')[1:3])) for l in open(f).read().split()[1:]}
def dseg(p,a,b):
    ax,ay=a; bx,by=b; dx,dy=bx-ax,by-ay; L=dx*dx+dy*dy
    t=0 if L==0 else max(0,min(1,((p[0]-ax)*dx+(p[1]-ay)*dy)/L))
    return math.hypot(p[0]-ax-t*dx,p[1]-ay-t*dy)
P=poly(sys.argv[1]); segs=list(zip(P,P[1:]))
cs=[rd(f) for f in sys.argv[2:]]
lo=min(min(c) for c in cs); hi=max(max(c) for c in cs)
for f,c in zip(sys.argv[2:],cs):
    first=c[min(c)]; last=c[max(c)]
    v=[]
    for n in range(lo,hi+1):
        p=c.get(n, first if n<min(c) else last)
        v.append(min(dseg(p,a,b) for a,b in segs))
    v.sort(); k=math.ceil(0.99*len(v))-1
    vm=sorted(v)
    print(f, 'p99 common grid %.4f'%v[k], 'max %.4f'%v[-1], 'n', len(v))
